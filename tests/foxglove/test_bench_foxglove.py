"""`host bench foxglove` runs end to end: both kinds, a client that did receive (no timing asserted)."""

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_bench_foxglove_reports_both_kinds_and_its_goals():
    r = subprocess.run([sys.executable, "-m", "host.cli", "bench", "foxglove", "--repeats", "1", "--duration", "3",
                        "--json"], capture_output=True, text=True, cwd=REPO, timeout=600)
    assert r.returncode in (0, 4), r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("realtime_factor_no_foxglove", "realtime_factor_foxglove", "realtime_factor_ratio",
                "host_ms_p99_no_foxglove", "host_ms_p99_foxglove", "host_ms_p99_ratio"):
        assert out[key] > 0, key
    steps = out["steps_per_run"][0]
    assert 0 < out["client_step_messages"][0] <= steps == 90  # 3 s at 30 Hz; the client saw the run it measured
    assert out["client_image_messages"][0] > 0
    assert out["goals_met"] == (not out["misses"]) and isinstance(out["misses"], list)
