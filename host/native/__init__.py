"""The runtime's compiled helper (built by ``make setup``: ``python -m sim.native.build``).

:func:`load` returns the cffi module, or None (one warning per process) when it was not built:
the run log then formats its rows in Python, on its writer thread.
"""

from __future__ import annotations

import logging
import os

log = logging.getLogger(__name__)
_warned = False

DISABLE_ENV = "HOST_NATIVE"  # HOST_NATIVE=0 forces the pure-Python formatter


def load():
    """The compiled module (``.ffi``, ``.lib``), or None."""
    global _warned
    if os.environ.get(DISABLE_ENV, "1") == "0":
        return None
    try:
        from host.native import _host_native  # type: ignore[attr-defined]
    except ImportError as exc:
        if not _warned:
            _warned = True
            log.warning("the compiled run-log formatter (host/native) is not built (%s): formatting rows "
                        "in Python; build it with 'make setup'", exc)
        return None
    return _host_native
