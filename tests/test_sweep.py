"""host sweep: the grid, the overrides on the raw files, failed runs as rows, the CSV and the picture."""

import csv
import json

import pytest
import yaml

from host.cli.sweep_grid import SweepError, apply_value, grid, parse_override, pareto_front, split_values


def test_values_split_on_top_level_commas_only():
    assert split_values("0,0.05, 7.5") == ["0", "0.05", "7.5"]
    assert split_values("[1,0,0],[2,0,1.57]") == ["[1,0,0]", "[2,0,1.57]"]


def test_overrides_set_values_broadcast_scalars_and_scale_by_factors():
    m = {"tde": {"k_p": [8.0, 8.0, 8.0], "band": 0.015}, "geometry": {"mass_kg": 10.0}}
    apply_value(m, "tde.k_p", "4")  # a scalar for a per-axis triple: every axis
    assert m["tde"]["k_p"] == [4, 4, 4]
    apply_value(m, "tde.k_p", "x2")
    assert m["tde"]["k_p"] == [8, 8, 8]
    apply_value(m, "geometry.mass_kg", "x0.5")
    assert m["geometry"]["mass_kg"] == 5.0
    apply_value(m, "tde.band", "[1, 2]")
    assert m["tde"]["band"] == [1, 2]
    apply_value(m, "tde.new_key", "3")  # the schema, not the sweep, decides whether it is known
    assert m["tde"]["new_key"] == 3
    with pytest.raises(SweepError):
        apply_value(m, "geometry.mass_kg.deeper", "1")
    with pytest.raises(SweepError):
        apply_value(m, "geometry.missing", "x2")  # nothing to scale


def test_parse_override_names_the_fix():
    with pytest.raises(SweepError, match="scenario, robot, gains"):
        parse_override("tde.k_p=1")
    with pytest.raises(SweepError, match="KEY=V1"):
        parse_override("gains.tde.k_p")
    o = parse_override("gains.tde.switching_gain=0,0.05")
    assert o.path == "gains.tde.switching_gain" and o.values == ("0", "0.05")


def test_grid_is_the_cartesian_product_times_seeds():
    a, b = parse_override("gains.x=1,2,3"), parse_override("robot.y=x1,x2")
    points = list(grid([a, b], 2, ["tde-smc", "kinematic"]))
    assert len(points) == 3 * 2 * 2 * 2
    assert len(set(points)) == len(points)


def test_pareto_front_keeps_the_non_dominated_points():
    pts = [(1.0, 5.0), (2.0, 3.0), (3.0, 4.0), (4.0, 1.0), (0.5, 9.0)]
    assert pareto_front(pts) == [4, 0, 1, 3]


def test_sweep_writes_one_row_per_run_and_a_failed_run_is_a_row(host_cli, tmp_path):
    out = tmp_path / "sw"
    r = host_cli("sweep", "paper", "--controller", "tde-smc", "--set", "gains.tde.switching_gain=0,7.5",
                 "--set", "gains.tde.k_p=8,oops", "--set", "robot.geometry.mass_kg=x1.2",
                 "--duration", "1.5", "--workers", "2", "--keep-runs", "--out", str(out))
    assert r.returncode == 0, r.stderr
    last = json.loads(r.stdout.strip().splitlines()[-1])
    assert last == {"runs": 4, "failed": 2, "csv": str(out / "sweep.csv"), "png": str(out / "sweep.png")}
    assert "run" in r.stderr and "failed" in r.stderr  # progress and the failures on stderr
    with open(out / "sweep.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        header = reader.fieldnames
        rows = list(reader)
    assert header[:4] == ["gains.tde.switching_gain", "gains.tde.k_p", "robot.geometry.mass_kg", "seed"]
    assert header[-1] == "error" and "rms_steady_m" in header and "chattering_steady_nm_per_s" in header
    assert len(rows) == 4
    failed = [row for row in rows if row["error"]]
    assert len(failed) == 2 and all(row["gains.tde.k_p"] == "oops" and "k_p" in row["error"] for row in failed)
    ok = {row["gains.tde.switching_gain"]: row for row in rows if not row["error"]}
    # the constant switching term is what chatters: K = 7.5 moves the torque far more than K = 0
    assert float(ok["7.5"]["chattering_nm_per_s"]) > 10 * float(ok["0"]["chattering_nm_per_s"])
    assert all(row["robot.geometry.mass_kg"] == "x1.2" for row in rows)
    # the factor reached the plant: the run's resolved robot has 1.2 x 10 kg
    cfg = yaml.safe_load((out / "runs" / "0000" / "config.yaml").read_text())
    assert cfg["robot"]["geometry"]["mass_kg"] == pytest.approx(12.0)
    assert (out / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_bad_key_is_one_line_and_exit_2(host_cli, tmp_path):
    r = host_cli("sweep", "paper", "--set", "gains.tde.k_p.sub=1", "--out", str(tmp_path / "x"))
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "k_p" in r.stderr


@pytest.mark.slow
def test_sweep_on_a_local_ray_cluster(host_cli, tmp_path):
    pytest.importorskip("ray")  # the optional extra: pip install '.[ray]'
    out = tmp_path / "ray"
    r = host_cli("sweep", "paper", "--controller", "tde-asmc", "--set", "gains.tde.band=0.015,0.05",
                 "--duration", "1", "--ray", "local", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1])["runs"] == 2
    with open(out / "sweep.csv", newline="") as fh:
        assert [row["error"] for row in csv.DictReader(fh)] == ["", ""]


def test_monte_carlo_samples_the_same_points_for_every_controller():
    from host.cli.sweep_grid import sample

    a, b = parse_override("gains.x=1,2,3"), parse_override("robot.y=x1,x2")
    runs = list(sample([a, b], 10, ["tde-asmc", "kinematic"]))
    assert len(runs) == 20
    by_seed = {}
    for controller, seed, point in runs:
        by_seed.setdefault(seed, set()).add(point)
    assert all(len(points) == 1 for points in by_seed.values())  # one point per seed, both controllers
    assert runs == list(sample([a, b], 10, ["tde-asmc", "kinematic"]))  # reproducible


def test_an_earlier_sweep_is_not_written_over_without_force(host_cli, tmp_path):
    (tmp_path / "sweep.csv").write_text("kept\n")
    r = host_cli("sweep", "paper", "--set", "gains.tde.band=0.015", "--duration", "0.1", "--out", str(tmp_path))
    assert r.returncode == 2 and "--force" in r.stderr
    assert (tmp_path / "sweep.csv").read_text() == "kept\n"
