"""What the benches share: interleaved rounds, median with min–max, goals judged (a value not
measured is a miss), exit status 4 on a miss."""

from __future__ import annotations

import argparse
import math

from host.cli import bench, bench_runs
from host.cli.bench_runs import ChildRun, Variant, interleaved, judge, spread


def test_runs_are_interleaved_round_by_round(monkeypatch):
    order = []

    def fake(variant, duration_s):  # noqa: ANN001
        order.append(variant.name)
        return ChildRun({"realtime_factor": float(len(order))}, 50.0)

    monkeypatch.setattr(bench_runs, "run_sim", fake)
    runs = interleaved([Variant("a", []), Variant("b", []), Variant("c", [])], 1.0, 3)
    assert order == ["a", "b", "c"] * 3
    assert [r.summary["realtime_factor"] for r in runs["b"]] == [2.0, 5.0, 8.0]


def test_spread_is_median_min_max():
    assert spread([3.0, 1.0, 10.0]) == {"median": 3.0, "min": 1.0, "max": 10.0, "runs": [3.0, 1.0, 10.0]}


def test_goals_judged_and_a_missing_value_is_a_miss():
    r = judge({"rtf": 31.0, "p99": 2.0, "nan": math.nan, "flag": True,
               "goals": {"rtf": ">= 30", "p99": "<= 3", "nan": "<= 1", "flag": ">= 1", "absent": "<= 1"}})
    assert r["goals_met"] is False
    assert [m.split(" ")[0] for m in r["goals_missed"]] == ["nan", "flag", "absent"]
    assert judge({"rtf": 29.9, "goals": {"rtf": ">= 30"}})["goals_missed"] == ["rtf = 29.9 (goal >= 30)"]
    assert judge({"rtf": 30.0, "goals": {"rtf": ">= 30"}})["goals_met"] is True


def test_a_missed_goal_exits_4_and_a_met_one_0(capsys):
    for value, status in ((10.0, 4), (40.0, 0)):
        args = argparse.Namespace(json=True, target="x",
                                  _bench=lambda a, v=value: judge({"rtf": v, "goals": {"rtf": ">= 30"}}))
        assert bench.run(args) == status
    assert '"goals_met": true' in capsys.readouterr().out
