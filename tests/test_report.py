"""host report: the picture and the self-contained page, for camera and state runs."""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from host.cli import main
from host.report import load_run

PANEL_PX = 3.6 * 80  # one row of panels at the report's dpi


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("report")
    out = {"vision": root / "vision", "state": root / "state"}
    assert main(["run", "--sim", "--scenario", "bench", "--feedback", "vision", "--duration", "3",
                 "--record", "--log", str(out["vision"]), "-q"]) == 0
    assert main(["run", "--sim", "--scenario", "bench", "--feedback", "state", "--duration", "3",
                 "--log", str(out["state"]), "-q"]) == 0
    return out


def test_a_camera_run_keeps_a_frame_and_its_calibration(runs: dict[str, Path]) -> None:
    rec = load_run(runs["vision"])
    assert rec.frame is not None and rec.frame.shape == (480, 640, 3)
    # the calibration beside it puts the robot's logged start where the marker is in the frame
    x, y = rec.steps["x_true_m"][0], rec.steps["y_true_m"][0]
    (u, v), = rec.camera.floor_to_pixel(np.array([[x, y, 0.0]]))
    assert 0 <= u < 640 and 0 <= v < 480
    assert load_run(runs["state"]).frame is None


def test_the_overlay_puts_measured_poses_on_the_marker(runs: dict[str, Path]) -> None:
    """Poses are measured on the marker's plane: projected there they land on the pixel the
    tracker found (projected onto the floor they would miss by several pixels)."""
    from host.recording import open_recording

    rec = load_run(runs["vision"])
    assert rec.marker_height_m > 0.05
    c = open_recording(runs["vision"]).columns
    ok = np.isfinite(c["x_m"])
    uv = rec.camera.floor_to_pixel(np.column_stack([c["x_m"][ok], c["y_m"][ok], np.full(ok.sum(), rec.marker_height_m)]))
    miss_px = np.hypot(uv[:, 0] - c["u_px"][ok], uv[:, 1] - c["v_px"][ok])
    assert np.max(miss_px) < 0.5


def test_report_has_the_camera_panel_only_for_camera_runs(runs: dict[str, Path], capsys) -> None:
    heights = {}
    for kind, folder in runs.items():
        assert main(["report", str(folder)]) == 0
        img = cv2.imread(str(folder / "report.png"))
        assert img is not None
        heights[kind] = img.shape[0]
    assert heights["vision"] - heights["state"] == pytest.approx(PANEL_PX, abs=2)


def test_html_page_is_self_contained_and_carries_the_figures(runs: dict[str, Path], tmp_path: Path, capsys) -> None:
    out = tmp_path / "compare.html"
    assert main(["report", str(runs["vision"]), str(runs["state"]), "-o", str(out)]) == 0
    page = out.read_text(encoding="utf-8")
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//|file:)""", page), "the page must need no other file"
    src = re.search(r'src="data:image/png;base64,([^"]+)"', page)
    assert src is not None
    picture = cv2.imdecode(np.frombuffer(base64.b64decode(src.group(1)), np.uint8), cv2.IMREAD_COLOR)
    assert picture.shape == cv2.imread(str(out.with_suffix(".png"))).shape
    # the runs overlaid in one column of panels, their headline figures side by side
    assert re.search(rf"<th></th><th>{runs['vision'].name}</th><th>{runs['state'].name}</th>", page)
    for folder in runs.values():
        rms_mm = 1e3 * json.loads((folder / "summary.json").read_text())["rms_position_error_m"]
        assert f"{rms_mm:.3g}" in page and folder.name in page


def test_report_output_must_be_png_or_html(runs: dict[str, Path], tmp_path: Path, capsys) -> None:
    assert main(["report", str(runs["state"]), "-o", str(tmp_path / "r.pdf")]) == 2
    assert ".png or an .html" in capsys.readouterr().err
