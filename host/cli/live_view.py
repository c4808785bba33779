"""``--view [HOST:]PORT``: the live view of a run (docs/view.md).

``attach_view(spec, ends, loop, trajectory, duration_s, scenario) -> close`` starts the server, hooks
``ends.feed.frame_observers`` (when there is a camera) and ``loop.step_observers``, prints
the URL on stderr (stdout stays the summary's, for ``--json``) and returns the function that
stops it.
"""

from __future__ import annotations

import errno
import logging
import sys
from typing import Callable

from host.cli import CliError

log = logging.getLogger(__name__)


def attach_view(spec: str, ends, loop, trajectory, duration_s: float,  # noqa: ANN001
                scenario: str | None = None, control=None) -> Callable[[], None]:  # noqa: ANN001
    """``control``: the run's :class:`host.operator.OperatorCommands` for ``--view-control``."""
    from host.view import (CameraAnnotator, CameraAnnotatorConfig, TopDownConfig, TopDownRenderer, ViewConfig,
                           ViewPublisher, ViewServer, is_loopback, reference_path)

    host, port = _parse(spec)
    config = ViewConfig(host=host, port=port)
    path = reference_path(trajectory)
    model = getattr(ends.localiser, "model", None)
    publisher = ViewPublisher()
    if ends.feed is not None and model is not None:
        markers = ends.localiser.markers.robots
        renderer = CameraAnnotator(model, path, CameraAnnotatorConfig(marker_height_m=markers[0].height_m))
        ends.feed.frame_observers.append(publisher.on_frame)
    else:  # state feedback in the sim: no pictures to annotate, draw the map
        arena = loop.config.arena
        renderer = TopDownRenderer(path, TopDownConfig(arena_m=(arena.width_m, arena.height_m) if arena else None,
                                                       margin_m=arena.margin_m if arena else 0.0))
    info = {"run_dir": str(loop.run_log.folder), "scenario": scenario, "controller": loop.controller.name,
            "feedback": "vision" if ends.feed is not None else "state",
            "where": "sim" if ends.world is not None else "bench", "duration_s": duration_s}
    server = ViewServer(publisher, renderer, config, info, control=control)
    try:
        url = server.start()
    except OSError as exc:
        raise _cannot_listen(host, port, exc) from None
    loop.step_observers.append(publisher.on_step)
    print(f"live view: {server.control_url}", file=sys.stderr, flush=True)
    if control is not None:
        print("live view: the controls are on (ARM, STOP = Space, arrows/WASD drive): whoever has this URL "
              "can drive the robot", file=sys.stderr, flush=True)
    if not is_loopback(host):
        print(f"live view: listening on {host}, not only this machine: anyone who can reach the port can watch"
              + (", and drive with the URL's token (sent in clear)" if control is not None else ""),
              file=sys.stderr, flush=True)
    return server.close


def check_view_address(spec: str, control: bool = False, allow_remote_control: bool = False) -> None:
    """Fail before anything is composed (on the bench: before the robot is armed) when the
    view's address is malformed or taken, or the controls would be reachable from elsewhere
    without ``--allow-remote-control``; ``attach_view`` binds it for real later."""
    import socket

    from host.view import is_loopback

    host, port = _parse(spec)
    if control and not is_loopback(host) and not allow_remote_control:
        raise CliError(f"--view-control on {host} would let anyone on the network who gets the URL drive the "
                       f"robot: keep --view on 127.0.0.1 (watch from elsewhere through 'ssh -L {port or 8765}:127.0.0.1:"
                       f"{port or 8765}'), or add --allow-remote-control")
    if port == 0:
        return
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server does
        try:
            probe.bind((host, port))
        except OSError as exc:
            raise _cannot_listen(host, port, exc) from None


def _parse(spec: str) -> tuple[str, int]:
    from host.view import parse_bind

    try:
        return parse_bind(spec)
    except ValueError as exc:
        raise CliError(f"--view {spec}: {exc}") from None


def _cannot_listen(host: str, port: int, exc: OSError) -> CliError:
    if exc.errno == errno.EADDRINUSE:
        return CliError(f"--view: port {port} on {host} is in use: pick another (--view {host}:{port + 1}) "
                        f"or let the system choose (--view {host}:0)")
    return CliError(f"--view: cannot listen on {host}:{port}: {exc.strerror or exc}")
