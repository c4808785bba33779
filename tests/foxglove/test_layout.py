"""docs/foxglove-layout.json names only topics the run has and columns steps.csv has."""

import json
import re
from pathlib import Path

from host.runlog import STEP_COLUMNS

REPO = Path(__file__).resolve().parents[2]
TOPICS = {"/step", "/pose/measured", "/pose/estimated", "/pose/reference", "/pose/true", "/tf", "/scene",
          "/camera/image", "/camera/annotations", "/camera/calibration", "/events"}


def _strings(node):
    if isinstance(node, dict):
        for k, v in node.items():
            yield k
            yield from _strings(v)
    elif isinstance(node, list):
        for v in node:
            yield from _strings(v)
    elif isinstance(node, str):
        yield node


def test_layout_refers_to_real_topics_and_columns_and_places_every_panel():
    layout = json.loads((REPO / "docs" / "foxglove-layout.json").read_text())
    panels = set(layout["configById"])
    placed = {s for s in _strings(layout["layout"]) if "!" in s}
    assert placed == panels  # every configured panel is on screen, and only those
    topics = {s.split(".")[0] for s in _strings(layout["configById"]) if s.startswith("/")}
    assert topics <= TOPICS and {"/camera/image", "/step", "/scene", "/events"} <= topics
    fields = [m.group(1) for s in _strings(layout["configById"]) if (m := re.match(r"^/step\.(\w+)$", s))]
    assert len(fields) >= 8 and set(fields) <= set(STEP_COLUMNS)
    from host.foxglove_bridge.channels import POSE_TOPICS

    assert TOPICS == {"/step", "/tf", "/scene", "/camera/image", "/camera/annotations", "/camera/calibration",
                      "/events", *POSE_TOPICS}
