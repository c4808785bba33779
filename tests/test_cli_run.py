"""`host run --sim` and `host report` as a user runs them, including bad input."""

import json
from pathlib import Path

import numpy as np
import pytest

from host.runlog import read_steps



def _one_line_error(r, *words):
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    for w in words:
        assert w in lines[0]


def test_unknown_scenario(host_cli):
    _one_line_error(host_cli("run", "--sim", "--scenario", "moon"), "unknown scenario 'moon'", "paper")


def test_unknown_controller(host_cli):
    _one_line_error(host_cli("run", "--sim", "--controller", "pid"), "unknown controller 'pid'")


def test_unknown_option(host_cli):
    _one_line_error(host_cli("run", "--sim", "--warp", "9"), "--warp")


def test_malformed_profile_file(host_cli, tmp_path):
    bad = tmp_path / "robot.yaml"
    bad.write_text("name: x\ngeometry: {mass_kg: heavy}\n")
    scen = tmp_path / "scen.yaml"
    text = (Path(__file__).parents[1] / "host/data/scenarios/bench.yaml").read_text()
    scen.write_text(text.replace("robot: bench", f"robot: {bad}"))
    _one_line_error(host_cli("run", "--sim", "--scenario", str(scen)), "mass_kg", "number")


def test_invalid_yaml(host_cli, tmp_path):
    scen = tmp_path / "scen.yaml"
    scen.write_text("name: [unclosed\n")
    _one_line_error(host_cli("run", "--sim", "--scenario", str(scen)), "not valid YAML")


def test_bench_run_without_port_is_a_clear_error(host_cli):
    _one_line_error(host_cli("run", "--camera", "0"), "--port")


def test_run_folder_has_config_steps_summary_and_report(host_cli, tmp_path):
    run = tmp_path / "run"
    r = host_cli("run", "--sim", "--scenario", "bench", "--feedback", "state", "--duration", "4",
                 "--json", "--log", str(run))
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    for key in ("controller", "scenario", "duration_s", "steps", "settle_s", "rms_position_error_m",
                "max_position_error_m", "rms_heading_error_rad", "chattering_nm_per_s", "sign_changes_per_s",
                "control_energy", "k_hat_max", "saturated_fraction", "realtime_factor"):
        assert key in summary
    assert summary["steps"] == 120
    assert json.loads((run / "summary.json").read_text())["steps"] == 120
    rows = (run / "steps.csv").read_text().strip().splitlines()
    assert len(rows) == 121  # header + one row per step
    assert (run / "config.yaml").is_file()
    r = host_cli("report", str(run))
    assert r.returncode == 0, r.stderr
    png = run / "report.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_report_of_a_missing_folder(host_cli, tmp_path):
    _one_line_error(host_cli("report", str(tmp_path / "nope")), "not a run folder")


def test_sim_is_deterministic(host_cli, tmp_path):
    outs = []
    for i in range(2):
        r = host_cli("run", "--sim", "--scenario", "bench", "--duration", "3", "--log", str(tmp_path / f"r{i}"))
        assert r.returncode == 0
        steps = read_steps(tmp_path / f"r{i}")
        outs.append({k: v for k, v in steps.items() if k != "host_ms"})  # the one wall-clock column
    assert outs[0].keys() == outs[1].keys()
    for key in outs[0]:
        np.testing.assert_array_equal(outs[0][key], outs[1][key], err_msg=key)


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGINT"])
def test_sigterm_and_ctrl_c_stop_flush_and_exit_0(tmp_path, signame):
    import signal
    import subprocess
    import sys
    import time

    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "host.cli", "run", "--sim", "--scenario", "paper",
                             "--duration", "1000", "--log", str(run)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    steps = run / "steps.csv"
    for _ in range(600):  # wait (bounded) until the run is really stepping
        if steps.is_file() and steps.stat().st_size > 20000:
            break
        time.sleep(0.05)
    proc.send_signal(getattr(signal, signame))
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    summary = json.loads((run / "summary.json").read_text())
    assert summary["stop_reason"] == "interrupted"
    rows = steps.read_text().strip().splitlines()
    assert len(rows) - 1 == summary["steps"]  # every step that ran is in the log
    assert "interrupted" in (run / "events.log").read_text()


def test_log_that_is_a_file_is_one_line(host_cli, tmp_path):
    target = tmp_path / "not-a-folder"
    target.write_text("x")
    _one_line_error(host_cli("run", "--sim", "--duration", "0.5", "--log", str(target)), "is a file")
