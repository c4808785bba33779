"""`make firmware` writes the sizes of every build; the L298N Uno build meets its budget."""

from __future__ import annotations

import json


def test_sizes_json_and_budget(built_firmware):
    sizes = json.loads((built_firmware / "sizes.json").read_text())
    assert {"uno", "uno_tb6612", "uno_dualpwm", "nanoatmega328", "nanoatmega328old"} <= set(sizes)
    for env, s in sizes.items():
        assert 1000 < s["flash_bytes"] < 32256 and 50 < s["ram_bytes"] < 2048, env
    assert sizes["uno"]["flash_bytes"] <= 6 * 1024
    assert sizes["uno"]["ram_bytes"] <= 400
