"""``--foxglove [HOST:]PORT``: the run served to Foxglove live (docs/foxglove.md).

``attach_foxglove(spec, ends, loop, trajectory) -> close`` starts the server, hooks
``ends.feed.frame_observers`` (when there is a camera) and ``loop.step_observers``, prints the
address on stderr (stdout stays the summary's) and returns the function that stops it.
"""

from __future__ import annotations

import errno
import socket
import sys
from typing import Callable

from host.cli import CliError

INSTALL = "pip install -e '.[foxglove]' (or: pip install foxglove-sdk)"


def import_sdk() -> None:
    """Fail with one line when the optional ``foxglove`` extra is not installed."""
    try:
        import foxglove  # noqa: F401
    except ImportError:
        raise CliError(f"the Foxglove output needs the foxglove-sdk package: {INSTALL}") from None


def parse(spec: str, option: str = "--foxglove") -> tuple[str, int]:
    from host.view import parse_bind

    try:
        return parse_bind(spec)
    except ValueError as exc:
        raise CliError(f"{option} {spec}: {exc}") from None


def check_address(spec: str) -> None:
    """Before anything is composed (on the bench: before the robot is armed): the SDK is there,
    the address is well formed and free."""
    import_sdk()
    host, port = parse(spec)
    if port == 0:
        return
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as exc:
            raise _cannot_listen(host, port, exc) from None


def scene_geometry(ends, loop, trajectory):  # noqa: ANN001
    """The run's fixed parts for the scene: the path, the arena, the camera when there is one."""
    from host.foxglove_bridge.channels import SceneGeometry
    from host.view import reference_path

    arena = loop.config.arena
    model = getattr(ends.localiser, "model", None) if ends.feed is not None else None
    markers = getattr(getattr(ends.localiser, "markers", None), "robots", None)
    return SceneGeometry(reference_path(trajectory),
                         (arena.width_m, arena.height_m, arena.margin_m) if arena else None,
                         camera_model=model, marker_height_m=markers[0].height_m if markers and model else 0.0)


def attach_foxglove(spec: str, ends, loop, trajectory) -> Callable[[], None]:  # noqa: ANN001
    import_sdk()
    from host.foxglove_bridge.live import FoxgloveLive, LiveConfig
    from host.view import is_loopback

    host, port = parse(spec)
    try:
        live = FoxgloveLive(LiveConfig(host=host, port=port), scene_geometry(ends, loop, trajectory),
                            ends.clock.now_s, lambda: loop.t0_s)
    except (OSError, RuntimeError) as exc:  # the SDK raises RuntimeError with the OS's reason
        raise _cannot_listen(host, port, exc) from None
    if ends.feed is not None:
        ends.feed.frame_observers.append(live.on_frame)
    loop.step_observers.append(live.on_step)
    print(f"foxglove: {live.url} (Foxglove: Open connection → Foxglove WebSocket → this URL)",
          file=sys.stderr, flush=True)
    if not is_loopback(host):
        print(f"foxglove: listening on {host}, not only this machine: there is no authentication, "
              "anyone who can reach the port can watch", file=sys.stderr, flush=True)
    return live.close


def _cannot_listen(host: str, port: int, exc: Exception) -> CliError:
    if getattr(exc, "errno", None) == errno.EADDRINUSE or "in use" in str(exc).lower():
        return CliError(f"--foxglove: port {port} on {host} is in use: pick another (--foxglove {host}:{port + 1}) "
                        f"or let the system choose (--foxglove {host}:0)")
    reason = getattr(exc, "strerror", None) or str(exc).splitlines()[0]
    return CliError(f"--foxglove: cannot listen on {host}:{port}: {reason}")
