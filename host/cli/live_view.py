"""``--view [HOST:]PORT``: the live view of a run (being built: see issue 6).

``attach_view(spec, ends, loop, trajectory, duration_s) -> close`` starts the server, hooks
``ends.feed.frame_observers`` (when there is a camera) and ``loop.step_observers``, and
returns the function that stops it.
"""

from __future__ import annotations

from host.cli import CliError


def attach_view(spec: str, ends, loop, trajectory, duration_s: float):  # noqa: ANN001
    raise CliError("--view is not available yet")
