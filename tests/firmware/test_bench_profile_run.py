"""`host run --bench DIR` on the bench path (a replayed video, the real firmware in simavr),
with Foxglove on: the profile supplies camera, port, calibration, controller and the Foxglove
address; the command line overrides the controller; a client receives the bench's frames."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from test_bench_replay import recording  # noqa: F401 (the fixture)

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "foxglove"))


@pytest.mark.avr
def test_run_from_the_bench_profile_serves_foxglove_on_the_bench(built_firmware, recording, calibration_dir,  # noqa: F811
                                                                tmp_path):
    from fox_helpers import watch

    from host.bench_profile import render_template
    from host.runlog import read_steps
    from sim.avr import AvrFirmware

    fw = AvrFirmware(clock=None, realtime=True)
    bench = tmp_path / "mybench"
    bench.mkdir()
    shutil.copytree(calibration_dir, bench / "cal")
    shutil.copy(recording, bench / "video.avi")
    (bench / "bench.yaml").write_text(render_template(camera="video.avi", port=fw.port_url, calibration="cal",
                                                      controller="kinematic", foxglove="127.0.0.1:0"))
    try:
        proc = subprocess.Popen([sys.executable, "-m", "host.cli", "run", "--bench", str(bench), "--controller",
                                 "tde-asmc", "--yes", "--duration", "3", "--json", "--log", str(tmp_path / "run")],
                                cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        lines, url = [], []
        found = threading.Event()

        def drain() -> None:
            for line in proc.stderr:  # type: ignore[union-attr]
                lines.append(line)
                m = re.search(r"foxglove: (ws://\S+)", line)
                if m and not url:
                    url.append(m.group(1))
                    found.set()
            found.set()

        threading.Thread(target=drain, daemon=True).start()
        found.wait(120)
        assert url, "".join(lines)[-2000:]
        got = watch(url[0], 60.0, topics={"/step", "/camera/image", "/pose/measured"})
        proc.wait(timeout=120)
        assert proc.returncode == 0, "".join(lines)[-2000:]
        summary = json.loads(proc.stdout.read().strip().splitlines()[-1])  # type: ignore[union-attr]
    finally:
        fw.close()
    assert summary["controller"] == "tde-asmc"  # the flag won over the profile's kinematic
    assert summary["frames"] >= 60 and summary["link"]["commands_sent"] >= 60  # the profile's camera and port
    config = (tmp_path / "run" / "config.yaml").read_text()
    assert str(bench / "video.avi") in config and fw.port_url in config
    assert len(got.messages["/camera/image"]) > 20 and got.messages["/pose/measured"]
    steps = read_steps(tmp_path / "run")
    assert len(got.messages["/step"]) > 0.5 * len(steps["t_s"])
