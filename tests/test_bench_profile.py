"""The bench profile: `host init-bench DIR` writes bench.yaml; --bench DIR fills the options of
run, doctor and calibrate; a flag wins over it; a bad file is one line (exit 2)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from test_doctor import fake_firmware  # noqa: F401 (the fixture)

REPO = Path(__file__).resolve().parents[1]


def host(*argv: str) -> subprocess.CompletedProcess:
    """The command in this process (no interpreter start-up: these are quick commands)."""
    import contextlib
    import io

    from host.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(list(argv))
    return subprocess.CompletedProcess(list(argv), status, out.getvalue(), err.getvalue())


def test_init_bench_writes_a_commented_profile_that_reads_back_and_is_never_overwritten(tmp_path):
    from host.bench_profile import load_bench_profile

    bench = tmp_path / "bench"
    r = host("init-bench", str(bench), "--camera", "0", "--port", "/dev/ttyUSB0", "--baud", "57600")
    assert r.returncode == 0, r.stderr
    text = (bench / "bench.yaml").read_text()
    assert sum(line.startswith("#") for line in text.splitlines()) > 15  # the file explains itself
    keys = {line.split(":")[0] for line in text.splitlines() if line and not line.startswith("#")}
    assert keys == {"format", "version", "camera", "port", "baud", "calibration", "motor", "scenario",
                    "controller", "view", "foxglove"}
    profile, base = load_bench_profile(bench)
    assert (profile.camera, profile.port, profile.baud, profile.calibration, profile.scenario) == \
        ("0", "/dev/ttyUSB0", 57600, ".", "bench")
    assert profile.view is None and profile.foxglove is None and profile.motor is None and base == bench
    assert (bench / "markers.yaml").is_file()  # for host calibrate colour --bench to fill in
    (bench / "bench.yaml").write_text(text.replace("57600", "115200"))
    r = host("init-bench", str(bench))
    assert r.returncode == 2 and "--force" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "115200" in (bench / "bench.yaml").read_text()
    assert host("init-bench", str(bench), "--force").returncode == 0
    assert load_bench_profile(bench)[0].port is None


@pytest.mark.parametrize("text, words", [
    ("baud: fast\n", ["baud", "'fast'", "bits per second"]),
    ("baud: -9600\n", ["baud", "-9600", "bits per second"]),
    ("cameras: 0\n", ["unknown key 'cameras'", "camera, port"]),
    ("version: 7\n", ["version", "7", "reads up to 1"]),
    ("format: ros\n", ["format", "'ros'", "tde-robot-bench"]),
    ("view: yes\n", ["view", "True", "[HOST:]PORT"]),
    ("- camera\n", ["mapping"]),
    ("camera: [0\n", ["not valid YAML"]),
])
def test_a_bad_profile_is_one_line_naming_file_key_value_and_what_is_allowed(tmp_path, capsys, text, words):
    from host.cli import main

    (tmp_path / "bench.yaml").write_text(text)
    for command in (("doctor",), ("run",), ("calibrate", "floor")):
        assert main([*command, "--bench", str(tmp_path)]) == 2, command
        line, = capsys.readouterr().err.strip().splitlines()
        assert str(tmp_path / "bench.yaml") in line and all(w in line for w in words), line


def test_a_missing_profile_says_how_to_make_it(tmp_path):
    r = host("doctor", "--bench", str(tmp_path / "nowhere"))
    assert r.returncode == 2 and "host init-bench" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def _bench(tmp_path: Path, calibration_dir: Path, **values) -> Path:
    """A bench folder: the profile, and the calibration in a sub-folder (paths relative to it)."""
    from host.bench_profile import render_template

    bench = tmp_path / "mybench"
    bench.mkdir()
    shutil.copytree(calibration_dir, bench / "cal")
    (bench / "bench.yaml").write_text(render_template(calibration="cal", **values))
    return bench


def test_doctor_reads_camera_port_and_calibration_from_the_profile_and_a_flag_wins(tmp_path, calibration_dir,
                                                                                     fake_firmware):
    from test_doctor import image_folder

    fw = fake_firmware()
    bench = _bench(tmp_path, calibration_dir, camera="frames", port=fw.url)
    image_folder(bench / "frames", 640, 480)
    r = host("doctor", "--bench", str(bench), "--json", "--seconds", "0.3")
    found = {f["check"]: f for f in json.loads(r.stdout.strip().splitlines()[-1])}
    assert found[f"port {fw.url}"]["status"] == "ok"  # the fake firmware answered the handshake
    assert any(c.startswith("camera ") and c.endswith("frames") for c in found)
    assert found["camera.yaml"]["status"] == "ok" and str(bench / "cal") in json.dumps(found)
    # a flag given on the command line wins over the file
    r = host("doctor", "--bench", str(bench), "--port", "/dev/ttyNOPE", "--json", "--seconds", "0.3")
    checks = {f["check"] for f in json.loads(r.stdout.strip().splitlines()[-1])}
    assert "port /dev/ttyNOPE" in checks and f"port {fw.url}" not in checks


def test_calibrate_colour_reads_and_writes_the_profiles_calibration_folder(tmp_path, calibration_dir):
    """--markers, --calibration, --floor and the output default to the bench's files."""
    import cv2

    from host.interfaces import Pose2D
    from sim.camera import MarkerRenderer, load_software_camera_config

    bench = _bench(tmp_path, calibration_dir)
    markers = bench / "cal" / "markers.yaml"
    before = markers.read_text()
    frame = MarkerRenderer(load_software_camera_config(), seed=1).render(0.0, {"robot": Pose2D(0.1, 0.05, 0.3)}, 0)
    cv2.imwrite(str(tmp_path / "frame.png"), frame.image)
    r = host("calibrate", "colour", str(tmp_path / "frame.png"), "--at", "0.1,0.05,0.3", "--bench", str(bench),
             "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1]) and markers.read_text() != before
    r = host("calibrate", "colour", str(tmp_path / "frame.png"), "--at", "0.1,0.05,0.3")
    assert r.returncode == 2 and "--markers" in r.stderr and "--bench" in r.stderr


def test_run_bench_refuses_sim(tmp_path, calibration_dir):
    bench = _bench(tmp_path, calibration_dir)
    r = subprocess.run([sys.executable, "-m", "host.cli", "run", "--sim", "--bench", str(bench)], capture_output=True,
                       text=True, cwd=REPO, timeout=120)
    assert r.returncode == 2 and "--bench" in r.stderr


def test_pictures_on_the_command_line_win_over_the_profiles_camera(tmp_path, calibration_dir):
    """calibrate colour IMAGE --bench: the image is used, not the profile's (absent) camera 7."""
    import cv2

    from host.interfaces import Pose2D
    from sim.camera import MarkerRenderer, load_software_camera_config

    bench = _bench(tmp_path, calibration_dir, camera="7")
    frame = MarkerRenderer(load_software_camera_config(), seed=2).render(0.0, {"robot": Pose2D(0.0, 0.0, 0.0)}, 0)
    cv2.imwrite(str(tmp_path / "frame.png"), frame.image)
    assert host("calibrate", "colour", str(tmp_path / "frame.png"), "--at", "0,0,0", "--bench", str(bench)).returncode == 0
    r = host("calibrate", "colour", "--at", "0,0,0", "--bench", str(bench))  # no image: the profile's camera
    assert r.returncode == 2 and "camera device 7 cannot be opened" in r.stderr.strip().splitlines()[-1], r.stderr


def test_every_key_of_the_profile_reaches_its_run_option_and_flags_win(tmp_path, calibration_dir):
    """run's options from the profile, paths resolved against its folder, baud through to --baud."""
    from host.cli import parse_args
    from host.cli.bench_options import apply_bench
    from host.cli.run import BENCH_OPTIONS

    bench = _bench(tmp_path, calibration_dir, camera="1", port="socket://127.0.0.1:9", baud=57600, motor="motor.yaml",
                   scenario="paper", controller="kinematic", view="8765", foxglove="127.0.0.1:8766")
    args = parse_args(["run", "--bench", str(bench)])
    apply_bench(args, BENCH_OPTIONS)
    assert (args.camera, args.port, args.baud, args.calibration, args.motor, args.scenario, args.controller,
            args.view, args.foxglove) == ("1", "socket://127.0.0.1:9", 57600, str(bench / "cal"),
                                          str(bench / "motor.yaml"), "paper", "kinematic", "8765", "127.0.0.1:8766")
    args = parse_args(["run", "--bench", str(bench), "--baud", "9600", "--camera", "0", "--calibration", "elsewhere"])
    apply_bench(args, BENCH_OPTIONS)
    assert (args.baud, args.camera, args.calibration, args.port) == (9600, "0", "elsewhere", "socket://127.0.0.1:9")
