"""Host side of the robot link: protocol v1 codec and the :class:`ProtocolLink`.

    from host.link import LinkConfig, open_link, ProtocolLink
    link = open_link("/dev/ttyUSB0", LinkConfig(), WallClock())     # or socket://IP:PORT
    link = ProtocolLink(model.transport, LinkConfig(), vclock)      # in-process, no threads
"""

from host.link.link import (RESYNC, LinkConfig, LinkFailure, ProtocolLink, open_link, open_serial,
                            stop_on_sigterm)

__all__ = ["RESYNC", "LinkConfig", "LinkFailure", "ProtocolLink", "open_link", "open_serial", "stop_on_sigterm"]
