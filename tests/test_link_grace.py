"""A link lost for longer than the grace ends the run: stop_reason link_lost, exit status 3;
the grace is a scenario key and a CLI option, finite and positive (sim, firmware model)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from host.runlog import read_steps


def test_a_link_cut_longer_than_the_grace_ends_the_run_with_exit_3(host_cli, tmp_path):
    run = tmp_path / "run"
    r = host_cli("run", "--sim", "--firmware", "model", "--fault", "link_cut@1-4", "--link-grace", "0.5",
                 "--duration", "5", "--log", str(run), "--json")
    assert r.returncode == 3, r.stderr
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["stop_reason"] == "link_lost" and summary["safety_events"]["link_lost"] == 1
    assert json.loads((run / "summary.json").read_text())["stop_reason"] == "link_lost"
    events = (run / "events.log").read_text().splitlines()
    held = [e for e in events if "motion held: link lost" in e]
    ended = [e for e in events if "beyond the 0.5 s grace" in e]
    assert len(held) == 1 and len(ended) == 1
    t_held, t_end = float(held[0].split()[0]), float(ended[0].split()[0])
    # the telemetry-age rule (200 ms) sees the silent cut, and the run ends one grace later
    assert 1.2 <= t_held < 1.3 and t_end - t_held == pytest.approx(0.5, abs=0.04)
    cols = read_steps(run)
    lost = cols["t_s"] >= t_held
    assert lost.sum() >= 14  # every period (1/30 s) of the grace stepped (virtual clock: exact)
    assert np.all(cols["duty_r"][lost] == 0) and np.all(cols["duty_l"][lost] == 0)
    assert np.all(cols["moving"][lost] == 0)
    assert cols["t_s"][-1] < 1.9  # it did not run on to the end of the cut or the duration


@pytest.mark.parametrize("value", ["nan", "inf", "0", "-1"])
def test_link_grace_must_be_finite_and_positive(host_cli, value):
    r = host_cli("run", "--sim", "--duration", "1", "--link-grace", value)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "--link-grace" in r.stderr and "Traceback" not in r.stderr


def test_the_scenario_key_is_checked_too(host_cli, tmp_path):
    from host.config import resolve

    text = resolve("scenarios", "bench").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text + "\nlink_lost_grace_s: .nan\n")
    r = host_cli("run", "--sim", "--scenario", str(bad), "--duration", "1")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "link_lost_grace_s" in r.stderr
