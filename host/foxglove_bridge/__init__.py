"""The run in Foxglove (https://foxglove.dev): live over its WebSocket protocol, or as an MCAP
file, in Foxglove's standard message types, built with the official ``foxglove-sdk``.

:mod:`host.foxglove_bridge.channels` builds every message (shared by both);
:mod:`host.foxglove_bridge.live` serves a run as it happens (``host run --foxglove``);
:mod:`host.foxglove_bridge.export` writes a run folder as ``run.mcap`` (``host export --mcap``).
See docs/foxglove.md. Needs the ``foxglove`` extra (``pip install -e '.[foxglove]'``).
"""
