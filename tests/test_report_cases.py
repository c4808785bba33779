"""host report on logs that are not whole (empty, header only, cut, damaged, no summary), the
fast column reader against numpy's, the decimation, any number of runs overlaid, and sweeps."""

from __future__ import annotations

import csv
import json
import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from host.report import decimate, load_run
from host.runlog import STEP_COLUMNS
from host.steps_table import StepsError, read_step_table


@pytest.fixture(scope="module")
def one_run(tmp_path_factory) -> Path:
    from host.cli import main

    out = tmp_path_factory.mktemp("cases") / "run"
    assert main(["run", "--sim", "--scenario", "bench", "--feedback", "state", "--duration", "2",
                 "--log", str(out), "-q"]) == 0
    return out


def _copy(run: Path, where: Path) -> Path:
    dst = where / run.name
    shutil.copytree(run, dst)
    return dst


def _one_warning(stderr: str, words: str) -> None:
    lines = [ln for ln in stderr.strip().splitlines() if words in ln]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr


def test_an_empty_log_is_exit_2_in_one_line(host_cli, one_run, tmp_path):
    run = _copy(one_run, tmp_path)
    (run / "steps.csv").write_bytes(b"")
    r = host_cli("report", str(run))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "steps.csv" in r.stderr and "empty" in r.stderr and "Traceback" not in r.stderr
    assert not (run / "report.png").exists()


def test_a_header_only_log_is_drawn_with_a_warning(host_cli, one_run, tmp_path):
    run = _copy(one_run, tmp_path)
    header = (run / "steps.csv").read_text().splitlines()[0]
    (run / "steps.csv").write_text(header + "\n")
    r = host_cli("report", str(run))
    assert r.returncode == 0, r.stderr
    _one_warning(r.stderr, "no steps")
    assert cv2.imread(str(run / "report.png")) is not None
    assert "no steps" in (run / "report.html").read_text()


def test_a_cut_log_reads_its_complete_rows_and_says_so(host_cli, one_run, tmp_path):
    run = _copy(one_run, tmp_path)
    text = (run / "steps.csv").read_text()
    rows = text.count("\n") - 1
    (run / "steps.csv").write_text(text[: len(text) - 40])  # killed in the middle of the last row
    (run / "summary.json").unlink()  # ... before it wrote its summary
    r = host_cli("report", str(run))
    assert r.returncode == 0, r.stderr
    _one_warning(r.stderr, "last row is cut")
    _one_warning(r.stderr, "no summary.json")
    rec = load_run(run)
    assert len(rec.steps["t_s"]) == rows - 1 and np.all(np.isfinite(rec.steps["t_s"]))
    page = (run / "report.html").read_text()
    assert "last row is cut" in page and "no summary.json" in page


def test_damaged_rows_are_left_out_and_counted(one_run, tmp_path):
    run = _copy(one_run, tmp_path)
    lines = (run / "steps.csv").read_text().splitlines()
    lines[10] = lines[10][:20]  # too few fields
    lines[20] = lines[20].replace(",", ",x", 1)  # not a number
    (run / "steps.csv").write_text("\n".join(lines) + "\n")
    table = read_step_table(run / "steps.csv")
    assert table.rows == len(lines) - 3
    assert len(table.problems) == 1 and "2 damaged rows" in table.problems[0]
    good = np.loadtxt(run / "steps.csv", delimiter=",", skiprows=1, max_rows=8)
    np.testing.assert_array_equal(np.column_stack([table.columns[c] for c in STEP_COLUMNS])[:8], good)


def test_the_reader_gives_numpy_s_values_bit_for_bit(one_run):
    path = one_run / "steps.csv"
    table = read_step_table(path)
    ref = np.loadtxt(path, delimiter=",", skiprows=1)
    got = np.column_stack([table.columns[c] for c in STEP_COLUMNS])
    np.testing.assert_array_equal(got, ref)  # NaN where NaN
    assert np.isnan(got).any() and table.problems == []
    sub = read_step_table(path, ["y_ref_m", "t_s", "no_such_column"])
    assert list(sub.columns) == ["y_ref_m", "t_s"]
    np.testing.assert_array_equal(sub.columns["y_ref_m"], ref[:, STEP_COLUMNS.index("y_ref_m")])


def test_an_empty_file_is_a_steps_error(tmp_path):
    (tmp_path / "steps.csv").write_text("")
    with pytest.raises(StepsError, match="empty"):
        read_step_table(tmp_path / "steps.csv")


def test_decimation_keeps_every_bucket_s_extremes():
    rng = np.random.default_rng(1)
    t = np.arange(100_000) * 1e-3
    y = rng.normal(size=t.size)
    y[54_321] = 40.0  # one spike
    y[1000:1500] = np.nan  # a gap
    xd, yd = decimate(t, y, 4000)
    assert len(xd) <= 4000 and np.all(np.diff(xd) > 0)
    assert 40.0 in yd and np.nanmin(yd) == np.nanmin(y) and np.nanmax(yd) == np.nanmax(y)
    assert np.isnan(yd).any()  # the gap stays a gap
    # each bucket's min and max are there
    size = -(-len(y) // 2000)
    for b in (0, 7, 1999):
        chunk = y[b * size:(b + 1) * size]
        if np.isfinite(chunk).any():
            assert np.nanmax(chunk) in yd and np.nanmin(chunk) in yd
    short = np.arange(10.0)
    assert decimate(short, short, 4000)[1] is short


def _tab_colour_pixels(img: np.ndarray, rgb: tuple[int, int, int]) -> int:
    bgr = np.array(rgb[::-1], dtype=int)
    return int((np.abs(img.astype(int) - bgr).sum(axis=2) < 30).sum())


def test_any_number_of_runs_overlay_with_their_figures_side_by_side(host_cli, one_run, tmp_path):
    runs = []
    for k in range(3):
        dst = tmp_path / f"run{k}"
        shutil.copytree(one_run, dst)
        s = json.loads((dst / "summary.json").read_text())
        s["rms_position_error_m"] = 0.001 * (k + 1) + 0.000123  # tell them apart in the table
        (dst / "summary.json").write_text(json.dumps(s))
        table = np.loadtxt(dst / "steps.csv", delimiter=",", skiprows=1)
        for name in ("x_true_m", "tau_r_nm", "s_1"):  # drawn apart, so that none hides another
            table[:, STEP_COLUMNS.index(name)] += 0.1 * k
        np.savetxt(dst / "steps.csv", table, delimiter=",", header=",".join(STEP_COLUMNS), comments="", fmt="%.9g")
        runs.append(dst)
    out = tmp_path / "all.html"
    r = host_cli("report", *map(str, runs), "-o", str(out))
    assert r.returncode == 0, r.stderr
    page = out.read_text()
    assert re.search(r"<th></th><th>run0</th><th>run1</th><th>run2</th>", page)
    row = re.search(r"<tr><td>RMS position error \[mm\]</td>(.*?)</tr>", page).group(1)
    assert re.findall(r"<td>([\d.]+)</td>", row) == ["1.12", "2.12", "3.12"]
    img = cv2.imread(str(out.with_suffix(".png")))
    single = tmp_path / "single.png"
    assert host_cli("report", str(runs[0]), "-o", str(single)).returncode == 0
    assert img.shape[0] == cv2.imread(str(single)).shape[0]  # one column of panels, overlaid
    # a colour per run (matplotlib's C0, C1, C2), each drawn; no fourth (C3) where there are three
    drawn = [_tab_colour_pixels(img, rgb) for rgb in ((31, 119, 180), (255, 127, 14), (44, 160, 44))]
    assert min(drawn) > 60 and _tab_colour_pixels(img, (214, 39, 40)) < 10, drawn


SWEEP_ROWS = [  # host sweep's format: override keys, seed, summary keys, error
    ("0.5", "tde-asmc", 0, 0.0101, 0.031, 12.0, 3.1, 0.01, "completed", ""),
    ("0.5", "tde-asmc", 1, 0.0113, 0.034, 12.5, 3.0, 0.02, "completed", ""),
    ("1.0", "tde-asmc", 0, 0.0071, 0.022, 15.0, 3.4, 0.03, "completed", ""),
    ("1.0", "tde-asmc", 1, 0.0069, 0.020, 15.2, 3.5, 0.03, "completed", ""),
    ("2.0", "tde-asmc", 0, "", "", "", "", "", "", "gains.k_p: must be positive"),
    ("0.5", "tde-smc", 0, 0.0150, 0.041, 30.0, "", 0.10, "completed", ""),
    ("1.0", "tde-smc", 0, 0.0120, 0.036, 33.0, "", 0.12, "arena edge", ""),
]
SWEEP_HEADER = ["gains.k_p", "controller", "seed", "rms_position_error_m", "max_position_error_m",
                "chattering_nm_per_s", "k_hat_max", "saturated_fraction", "stop_reason", "error"]


@pytest.fixture
def sweep_dir(tmp_path) -> Path:
    d = tmp_path / "sweep"
    d.mkdir()
    with open(d / "sweep.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(SWEEP_HEADER)
        w.writerows(SWEEP_ROWS)
    return d


def test_a_sweep_report_draws_every_figure_against_the_swept_key(host_cli, sweep_dir):
    (sweep_dir / "sweep.png").write_bytes(b"host sweep's own picture")
    r = host_cli("report", "--sweep", str(sweep_dir))
    assert r.returncode == 0, r.stderr
    assert (sweep_dir / "sweep.png").read_bytes() == b"host sweep's own picture"  # left alone
    img = cv2.imread(str(sweep_dir / "sweep-report.png"))
    assert img.shape[0] == pytest.approx(5 * 3.0 * 80, abs=2)  # five figures present: five panels
    page = (sweep_dir / "sweep-report.html").read_text()
    assert page.count("<tr") == 1 + len(SWEEP_ROWS)  # the header and every run
    assert page.count("<tr class=failed>") == 1 and "gains.k_p: must be positive" in page
    assert "<b>6.9</b>" in page  # the best RMS error (mm) is marked
    assert "arena edge" in page
    assert "gains.k_p, controller" in page


def test_sweep_errors_are_one_line(host_cli, sweep_dir, tmp_path, one_run):
    r = host_cli("report", "--sweep", str(tmp_path / "nothing"))
    assert r.returncode == 2 and "sweep.csv" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = host_cli("report", "--sweep", str(sweep_dir), str(one_run))
    assert r.returncode == 2 and "not both" in r.stderr
    r = host_cli("report")
    assert r.returncode == 2 and "--sweep" in r.stderr
    (sweep_dir / "sweep.csv").write_text("")
    r = host_cli("report", "--sweep", str(sweep_dir))
    assert r.returncode == 2 and "empty" in r.stderr and "Traceback" not in r.stderr


def test_the_report_of_a_real_host_sweep(host_cli, tmp_path):
    out = tmp_path / "sweep"
    r = host_cli("sweep", "paper", "--controller", "tde-asmc,tde-smc", "--set", "gains.tde.switching_gain=0,3",
                 "--duration", "1", "--workers", "1", "--out", str(out))
    assert r.returncode == 0, r.stderr
    r = host_cli("report", "--sweep", str(out))
    assert r.returncode == 0, r.stderr
    page = (out / "sweep-report.html").read_text()
    assert page.count("<tr") == 1 + 4 and "<th>gains.tde.switching_gain</th><th>controller</th><th>seed</th>" in page
    assert page.count("<td>tde-smc</td>") == 2 and page.count("<td>tde-asmc</td>") == 2
    assert cv2.imread(str(out / "sweep-report.png")) is not None and (out / "sweep.png").is_file()
