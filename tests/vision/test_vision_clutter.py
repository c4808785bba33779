"""The tracker keeps its target among same-colour clutter (issue 12, goal of item 1).

Clips made at test time by generators that know the truth (sim/clutter.py for a small
single-colour target; the software camera for the two-disc marker): look-alikes appear
mid-clip, gain and white balance drift, the target is smeared by motion and leaves the
view and comes back. Goal: on the target (<= 1.5 px) in >= 95 % of the frames where it is
visible, and a position reported on <= 2 % of the frames where it is not.
"""

from __future__ import annotations

import csv
import math

import cv2
import numpy as np

from host.interfaces import Pose2D
from host.vision.localiser import Localiser
from sim.camera import Distractor, MarkerRenderer
from sim.clutter import CLUTTER_BGR_BOUNDS, ClutterClipConfig, clutter_clip
from vision_helpers import run_host

ON_TARGET_PX = 1.5
TRUST = 0.5


def score(rows: list[tuple[bool, tuple[float, float] | None, tuple[float, float]]]) -> tuple[float, float, int, int]:
    """(on-target fraction of visible frames, reported fraction of invisible ones, counts)."""
    vis = [(uv, t) for visible, uv, t in rows if visible]
    invis = [uv for visible, uv, _t in rows if not visible]
    on = sum(1 for uv, t in vis if uv is not None and math.hypot(uv[0] - t[0], uv[1] - t[1]) <= ON_TARGET_PX)
    reported = sum(1 for uv in invis if uv is not None)
    return on / len(vis), reported / max(1, len(invis)), len(vis), len(invis)


def test_small_target_among_clutter_through_host_track(tmp_path):
    """The real CLI on a PNG sequence, BGR bounds that take in every look-alike too."""
    seq = tmp_path / "seq"
    seq.mkdir()
    truths = []
    for img, truth in clutter_clip(ClutterClipConfig(), seed=3):
        cv2.imwrite(str(seq / f"f{truth['index']:04d}.png"), img)
        truths.append(truth)
    out = tmp_path / "track.csv"
    lo, hi = CLUTTER_BGR_BOUNDS
    r = run_host("track", str(seq), "--csv", str(out), "--bgr", ",".join(map(str, lo)), ",".join(map(str, hi)))
    assert r.returncode == 0, r.stderr
    with open(out, newline="") as fh:
        csv_rows = list(csv.DictReader(fh))
    assert len(csv_rows) == len(truths)
    rows = []
    for row, t in zip(csv_rows, truths):
        uv = (float(row["u_px"]), float(row["v_px"])) if row["u_px"] else None
        assert (uv is not None) == (row["found"] == "1") == (row["state"] != "lost")
        rows.append((t["visible"], uv, t["uv"]))
    on, false_pos, n_vis, n_invis = score(rows)
    assert n_vis > 200 and n_invis > 50  # the clip really has both
    assert on >= 0.95, on
    assert false_pos <= 0.02, false_pos
    # the target came back: at least one frame says so, after the gap
    states = [row["state"] for row in csv_rows]
    back = max(i for i, t in enumerate(truths) if not t["visible"]) + 1
    assert "reacquired" in states[back:]


def test_seed_and_region_choose_the_target(tmp_path):
    """--at picks the clicked blob even when a bigger look-alike is in view from the start;
    --roi keeps every search inside the region."""
    cfg = ClutterClipConfig(frames=60)
    seq = tmp_path / "seq"
    seq.mkdir()
    truths = []
    for img, truth in clutter_clip(cfg, seed=4):
        k = truth["index"]
        # a look-alike disc three times the target's size, present from frame 0
        cv2.circle(img, (560, 420), 15, (40, 140, 245), -1, cv2.LINE_AA)
        cv2.imwrite(str(seq / f"f{k:04d}.png"), img)
        truths.append(truth)
    lo, hi = (",".join(map(str, b)) for b in CLUTTER_BGR_BOUNDS)
    u0, v0 = truths[5]["uv"]  # where a user would click in the first frame tracked
    out = tmp_path / "seeded.csv"
    r = run_host("track", str(seq), "--csv", str(out), "--bgr", lo, hi, "--at", f"{u0 + 3:.0f},{v0 - 2:.0f}",
                 "--start-frame", "5", "--end-frame", "50")
    assert r.returncode == 0, r.stderr
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(row["frame"]) for row in rows] == list(range(5, 50))
    for row in rows[1:]:  # (the first frame tracked is the tentative lock)
        t = truths[int(row["frame"])]["uv"]
        assert row["found"] == "1"
        assert math.hypot(float(row["u_px"]) - t[0], float(row["v_px"]) - t[1]) <= ON_TARGET_PX
    # a region that excludes the target: nothing is found, the big look-alike is outside it too
    out2 = tmp_path / "roi.csv"
    r = run_host("track", str(seq), "--csv", str(out2), "--bgr", lo, hi, "--roi", "0,0,100,100")
    assert r.returncode == 0, r.stderr
    with open(out2, newline="") as fh:
        assert all(row["found"] == "0" for row in csv.DictReader(fh))
    # the region holding only the big look-alike: it is found there, in frame pixels
    out3 = tmp_path / "roi3.csv"
    r = run_host("track", str(seq), "--csv", str(out3), "--bgr", lo, hi, "--roi", "520,380,100,90", "--end-frame", "5")
    assert r.returncode == 0, r.stderr
    with open(out3, newline="") as fh:
        rows3 = list(csv.DictReader(fh))
    assert all(math.hypot(float(row["u_px"]) - 560, float(row["v_px"]) - 420) < 1.0 for row in rows3[1:])


def _drift(img: np.ndarray, k: int, n: int) -> np.ndarray:
    """Auto-exposure and white balance drifting over the clip (±15 %, ±6 % per channel)."""
    ph = 2 * math.pi * k / n
    g = 1.0 + 0.15 * math.sin(ph)
    gains = np.array([g * (1.0 + 0.06 * math.sin(ph + off)) for off in (0.0, 2.1, 4.2)], np.float32)
    return np.clip(img.astype(np.float32) * gains + 0.5, 0, 255).astype(np.uint8)


def test_two_disc_marker_among_clutter(sw_config):
    """Look-alike discs of both patch colours appear mid-clip — a pair at the marker's
    spacing but 1.6x the size, single discs next to the path — and the robot is carried
    off the table and put back elsewhere."""
    robot = sw_config.markers.robots[0]
    fb, rb = robot.front.bgr, robot.rear.bgr
    extra = (
        Distractor("disc", 0.35, -0.30, (0.029,), fb), Distractor("disc", 0.26, -0.30, (0.029,), rb),
        Distractor("disc", -0.10, 0.22, (0.018,), fb), Distractor("disc", 0.10, -0.14, (0.018,), rb),
        Distractor("rect", -0.45, -0.45, (0.30, 0.03), fb),
    )
    plain = MarkerRenderer(sw_config.with_(distractors=()), seed=5)
    cluttered = MarkerRenderer(sw_config.with_(distractors=extra), seed=5)
    loc = Localiser(sw_config.camera, sw_config.markers)
    n = 150
    rows = []
    for k in range(n):
        t = k / 30
        if 95 <= k < 120:
            pose = Pose2D(9.0, 9.0, 0.0)  # lifted off the table
        elif k < 95:
            pose = Pose2D(-0.5 + 0.25 * t, 0.05 * math.sin(t), 0.1)
        else:
            pose = Pose2D(0.6 - 0.2 * (t - 4.0), 0.35, math.pi)
        r = cluttered if k >= 30 else plain
        frame = r.render(t, {"robot": pose}, k, {"robot": (0.25, 0.0, 0.0)} if k < 95 else None)
        (res,) = loc.localise(_drift(frame.image, k, n), t)
        visible = frame.truth["visible"]["robot"]
        m = res.measurement
        ok = res.track.found and m.confidence >= TRUST and res.track.one_disc is None
        rows.append((visible, res.track.centre_px if ok else None, frame.truth["marker_px"]["robot"]))
    on, false_pos, n_vis, n_invis = score(rows)
    assert n_invis == 25 and n_vis == 125
    assert on >= 0.95, on
    assert false_pos <= 0.02, false_pos
