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
                scenario: str | None = None) -> Callable[[], None]:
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
    server = ViewServer(publisher, renderer, config, info)
    try:
        url = server.start()
    except OSError as exc:
        raise _cannot_listen(host, port, exc) from None
    loop.step_observers.append(publisher.on_step)
    print(f"live view: {url}", file=sys.stderr, flush=True)
    if not is_loopback(host):
        print(f"live view: listening on {host}, not only this machine: there is no authentication, "
              "anyone who can reach the port can watch", file=sys.stderr, flush=True)
    return server.close


def check_view_address(spec: str) -> None:
    """Fail before anything is composed (on the bench: before the robot is armed) when the
    view's address is malformed or taken; ``attach_view`` binds it for real later."""
    import socket

    host, port = _parse(spec)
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
