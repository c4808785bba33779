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
                           ViewPublisher, ViewServer, is_loopback, parse_bind, reference_path)

    try:
        host, port = parse_bind(spec)
        config = ViewConfig(host=host, port=port)
    except ValueError as exc:
        raise CliError(f"--view {spec}: {exc}") from None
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
        if exc.errno == errno.EADDRINUSE:
            raise CliError(f"--view: port {port} on {host} is in use: pick another (--view {host}:{port + 1}) "
                           f"or let the system choose (--view {host}:0)") from None
        raise CliError(f"--view: cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    loop.step_observers.append(publisher.on_step)
    print(f"live view: {url}", file=sys.stderr, flush=True)
    if not is_loopback(host):
        print(f"live view: listening on {host}, not only this machine: there is no authentication, "
              "anyone who can reach the port can watch", file=sys.stderr, flush=True)
    return server.close
