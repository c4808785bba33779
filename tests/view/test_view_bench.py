"""`host bench view` runs end to end and reports both kinds of run (no timing is asserted)."""

import json


def test_bench_view_reports_both_kinds(host_cli):
    r = host_cli("bench", "view", "--repeats", "1", "--duration", "10", "--json", "--control")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("realtime_factor_no_view", "realtime_factor_view", "realtime_factor_ratio",
                "host_ms_p99_no_view", "host_ms_p99_view", "client_frames", "client_trace_samples"):
        assert key in out
    assert out["realtime_factor_no_view"] > 0 and out["realtime_factor_view"] > 0
    assert len(out["realtime_factor_runs_view"]) == 1
    assert out["client_trace_samples"][0] > 0  # the client did watch the run it measured
    # --control: the run had the controls on, and the client's commands (with the token) were taken
    assert out["control"] is True and out["client_control_posts"][0] > 0 and out["client_control_refused"] == [0]
