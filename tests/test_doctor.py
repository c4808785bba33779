"""`host ports` and `host doctor`: one line per check, exit 1 on a FAIL, never a traceback.

The port checks talk to a small fake firmware on a TCP socket (protocol v1 replies whose
version, state and battery the test chooses); the real firmware in simavr is in
tests/firmware/test_doctor_avr.py.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from host.link import protocol as P

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "host" / "data"


def host(*argv: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "host.cli", *argv], capture_output=True, text=True, cwd=cwd,
                          timeout=60)


def lines(r: subprocess.CompletedProcess) -> list[str]:
    return [line for line in r.stdout.splitlines() if line.strip()]


def line_of(r: subprocess.CompletedProcess, check: str) -> str:
    found = [line for line in lines(r) if line[6:].startswith(f"{check}: ")]  # "FAIL  check: …"
    assert len(found) == 1, f"no single '{check}' line in:\n{r.stdout}"
    return found[0]


def findings(r: subprocess.CompletedProcess) -> dict[str, dict]:
    rows = json.loads(r.stdout.strip().splitlines()[-1])
    assert all(set(row) == {"check", "status", "message", "fix"} for row in rows)
    return {row["check"]: row for row in rows}


def image_folder(path: Path, width: int, height: int, n: int = 3) -> Path:
    path.mkdir()
    for k in range(n):
        cv2.imwrite(str(path / f"{k:03d}.png"), np.full((height, width, 3), 90 + k, np.uint8))
    return path


# ------------------------------------------------------------------ a fake firmware
class FakeFirmware:
    """Answers HELLO, CONFIG, STOP, ARM and GET_TELEMETRY like the firmware, on socket://."""

    def __init__(self, protocol_version: int = 1, state: int = 0, battery_mv: int = 7400,
                 silent: bool = False, disarms: bool = True) -> None:
        self.protocol_version, self.state, self.battery_mv = protocol_version, state, battery_mv
        self.silent, self.disarms = silent, disarms
        self.received: list[int] = []  # message types, in order
        self._server = socket.create_server(("127.0.0.1", 0))
        self._server.settimeout(0.1)
        self.url = f"socket://127.0.0.1:{self._server.getsockname()[1]}"
        self._running = True
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while self._running:
            try:
                conn, _ = self._server.accept()
            except OSError:
                continue
            with conn:
                conn.settimeout(0.1)
                self._talk(conn)

    def _talk(self, conn: socket.socket) -> None:
        decoder = P.FrameDecoder()
        while self._running:
            try:
                data = conn.recv(256)
            except socket.timeout:
                continue
            except OSError:
                return
            if not data:
                return
            for item in decoder.feed(data):
                if isinstance(item, P.ProtocolError):
                    continue
                msg = P.Message.parse(item)
                self.received.append(msg.type)
                if not self.silent:
                    reply = self._reply(msg)
                    if reply:
                        conn.sendall(reply)

    def _reply(self, msg: P.Message) -> bytes | None:
        def ack() -> bytes:
            return P.Message(P.MsgType.ACK, msg.seq, bytes([msg.type])).wire()

        if msg.type == P.MsgType.HELLO:
            body = bytes([self.protocol_version, 1, 2, 3, 1, 1, 255, self.state, 1]) + P.Config().pack()
            return P.Message(P.MsgType.INFO, msg.seq, body).wire()
        if msg.type == P.MsgType.STOP:
            if self.disarms:
                self.state = 0
            return ack()
        if msg.type in (P.MsgType.CONFIG, P.MsgType.ARM):
            return ack()
        if msg.type == P.MsgType.GET_TELEMETRY:
            duty = 100 if self.state == 1 else 0
            body = P.TelemetryBody(self.state, 0, duty, duty, self.battery_mv, 1000, 0, 5, 0, 0, 0, 0, 0, 1).pack()
            return P.Message(P.MsgType.TELEMETRY, 1, body).wire()
        return None

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=2)
        self._server.close()


@pytest.fixture
def fake_firmware():
    made: list[FakeFirmware] = []

    def make(**kwargs) -> FakeFirmware:
        made.append(FakeFirmware(**kwargs))
        return made[-1]

    yield make
    for fw in made:
        fw.close()


# ------------------------------------------------------------------------ host ports
def _usb_ports_here() -> list:
    from host.cli.serial_ports import list_serial_ports

    return [p for p in list_serial_ports() if p.is_usb]


def test_ports_on_this_machine_says_there_are_none():
    if _usb_ports_here():
        pytest.skip("this machine has USB serial ports")
    r = host("ports")
    assert r.returncode == 1 and r.stderr == ""  # none found: exit 1
    assert len(lines(r)) == 1
    assert lines(r)[0].startswith("no USB serial ports found") and "cable" in r.stdout and "dialout" in r.stdout
    r = host("ports", "--json")
    assert r.returncode == 1 and json.loads(r.stdout.strip().splitlines()[-1]) == []


def _fake_comports(monkeypatch, entries) -> None:
    from serial.tools import list_ports

    monkeypatch.setattr(list_ports, "comports", lambda *a, **k: list(entries))


def _port(device: str, vid=None, pid=None, description="n/a", manufacturer=None) -> SimpleNamespace:
    hwid = "n/a" if vid is None else f"USB VID:PID={vid:04X}:{pid:04X} LOCATION=1-1"
    return SimpleNamespace(device=device, vid=vid, pid=pid, description=description, hwid=hwid,
                           manufacturer=manufacturer, serial_number=None)


def test_ports_lists_each_port_with_a_plain_words_guess(monkeypatch, capsys):
    from host.cli import main

    _fake_comports(monkeypatch, [
        _port("/dev/ttyS0"),
        _port("/dev/ttyUSB0", 0x1A86, 0x7523, "USB2.0-Serial", "QinHeng Electronics"),
        _port("/dev/ttyACM0", 0x2341, 0x0043, "Arduino Uno", "Arduino (www.arduino.cc)"),
        _port("/dev/ttyUSB1", 0x0403, 0x6001, "FT232R USB UART", "FTDI"),
        _port("/dev/ttyUSB2", 0x10C4, 0xEA60, "CP2102 USB to UART"),
        _port("/dev/ttyACM1", 0x303A, 0x1001, "USB JTAG/serial debug unit"),
        _port("/dev/ttyACM2", 0x1234, 0x5678, "Gadget"),
    ])
    assert main(["ports", "--json"]) == 0
    rows = {row["device"]: row for row in json.loads(capsys.readouterr().out.strip().splitlines()[-1])}
    assert "/dev/ttyS0" not in rows  # built-in UARTs only with --all
    assert rows["/dev/ttyUSB0"]["vid_pid"] == "1a86:7523" and "CH340" in rows["/dev/ttyUSB0"]["board_guess"]
    assert rows["/dev/ttyUSB0"]["manufacturer"] == "QinHeng Electronics"
    assert "Uno" in rows["/dev/ttyACM0"]["board_guess"]
    assert "FTDI" in rows["/dev/ttyUSB1"]["board_guess"]
    assert "CP210x" in rows["/dev/ttyUSB2"]["board_guess"]
    assert "ESP32-S3" in rows["/dev/ttyACM1"]["board_guess"]
    assert rows["/dev/ttyACM2"]["board_guess"] == "unknown USB device 1234:5678"
    assert main(["ports"]) == 0
    out = capsys.readouterr().out
    assert "/dev/ttyUSB0: CH340" in out and "[1a86:7523]" in out and "/dev/ttyS0" not in out
    assert main(["ports", "--all", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rows[-1]["device"] == "/dev/ttyS0" and rows[-1]["vid_pid"] is None


def test_ports_with_only_a_builtin_uart_says_no_usb_ports(monkeypatch, capsys):
    from host.cli import main

    _fake_comports(monkeypatch, [_port("/dev/ttyS4")])
    assert main(["ports"]) == 1  # no USB port: exit 1
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and out[0].startswith("no USB serial ports found") and "/dev/ttyS4" in out[0]


def test_ports_probe_reports_the_banner_or_no_answer(monkeypatch, capsys, fake_firmware):
    from host.cli import main

    ours, other, old = fake_firmware(), fake_firmware(silent=True), fake_firmware(protocol_version=2)
    _fake_comports(monkeypatch, [_port(ours.url, 0x1A86, 0x7523), _port(other.url, 0x0403, 0x6001),
                                 _port(old.url, 0x2341, 0x0043), _port("/dev/ttyNOPE", 0x10C4, 0xEA60)])
    assert main(["ports", "--probe", "--timeout", "0.6", "--json"]) == 0
    rows = {row["device"]: row for row in json.loads(capsys.readouterr().out.strip().splitlines()[-1])}
    assert rows[ours.url]["firmware"] == "tde-robot firmware 1.2.3, protocol v1, board uno"
    assert rows[ours.url]["banner"]["state"] == "DISARMED"
    assert rows[other.url]["firmware"].startswith("no answer (not our firmware, or it is not flashed")
    assert rows[other.url]["banner"] is None
    assert "protocol v2" in rows[old.url]["firmware"] and "v1" in rows[old.url]["firmware"].split("v2", 1)[1]
    assert rows["/dev/ttyNOPE"]["firmware"].startswith("cannot open")
    # the probe only says HELLO: it neither configures nor arms
    assert set(ours.received) == {P.MsgType.HELLO} and set(other.received) == {P.MsgType.HELLO}


# ----------------------------------------------------------------------- host doctor
def test_doctor_missing_camera_is_one_fail_line():
    if Path("/dev/video7").exists():
        pytest.skip("this machine has /dev/video7")
    r = host("doctor", "--camera", "7")
    assert r.returncode == 1, r.stdout + r.stderr
    assert "Traceback" not in r.stderr and r.stderr == ""  # OpenCV's own warnings are kept quiet too
    assert len(lines(r)) == 1
    assert lines(r)[0].startswith("FAIL  camera 7: camera device 7 cannot be opened") and " — fix: " in lines(r)[0]


def test_doctor_missing_port_is_one_fail_line():
    r = host("doctor", "--port", "/dev/ttyNOPE")
    assert r.returncode == 1 and r.stderr == ""
    assert len(lines(r)) == 1
    assert lines(r)[0].startswith("FAIL  port /dev/ttyNOPE: serial port /dev/ttyNOPE not found — fix: ")
    row = findings(host("doctor", "--port", "/dev/ttyNOPE", "--json"))["port /dev/ttyNOPE"]
    assert row["status"] == "FAIL" and "host ports" in row["fix"]


def test_doctor_port_with_no_firmware_on_it_fails_in_one_line(fake_firmware):
    silent = fake_firmware(silent=True)
    r = host("doctor", "--port", silent.url)
    assert r.returncode == 1 and r.stderr == ""
    assert len(lines(r)) == 1 and lines(r)[0].startswith(f"FAIL  port {silent.url}: no banner from the firmware")


def test_doctor_reports_the_firmware_and_leaves_it_stopped(fake_firmware):
    fw = fake_firmware(battery_mv=6120)
    r = host("doctor", "--port", fw.url)
    assert r.returncode == 0, r.stdout + r.stderr
    assert line_of(r, f"port {fw.url}").startswith(f"ok    port {fw.url}: tde-robot firmware 1.2.3 on uno")
    assert "protocol v1" in line_of(r, f"port {fw.url}")
    assert line_of(r, "firmware state").startswith("ok    firmware state: DISARMED when the host connected")
    assert line_of(r, "battery") == "ok    battery: 6.12 V (telemetry)"
    assert "250 ms" in line_of(r, "failsafe")
    assert P.MsgType.ARM not in fw.received
    assert fw.received[-1] == P.MsgType.STOP  # closing the link stops the robot


def test_doctor_names_a_protocol_mismatch(fake_firmware):
    fw = fake_firmware(protocol_version=2)
    r = host("doctor", "--port", fw.url, "--json")
    assert r.returncode == 1
    row = findings(r)[f"port {fw.url}"]
    assert row["status"] == "FAIL" and "protocol v2" in row["message"] and "needs v1" in row["message"]


def test_doctor_flags_a_firmware_found_armed_or_not_disarming(fake_firmware):
    armed = fake_firmware(state=1)
    r = host("doctor", "--port", armed.url)
    assert r.returncode == 1
    assert line_of(r, "firmware state").startswith("FAIL  firmware state: ARMED when the host connected")
    assert "DISARMED after STOP" in line_of(r, "firmware state")
    stuck = fake_firmware(state=1, disarms=False)
    r = host("doctor", "--port", stuck.url)
    assert r.returncode == 1 and "does not disarm" in line_of(r, "firmware state")
    flat = fake_firmware(battery_mv=0)
    r = host("doctor", "--port", flat.url)
    assert r.returncode == 0 and line_of(r, "battery").startswith("warn  battery: 0.00 V")


def test_doctor_calibration_from_the_shipped_data_is_ok(calibration_dir):
    r = host("doctor", "--calibration", str(calibration_dir))
    assert r.returncode == 0, r.stdout + r.stderr
    for name in ("camera.yaml", "floor.yaml", "markers.yaml", "capture.yaml"):
        assert line_of(r, name).startswith(f"ok    {name}: ")
    assert "640x480" in line_of(r, "camera.yaml")
    assert line_of(r, "motor.yaml").startswith("warn  motor.yaml: absent")
    assert "FAIL" not in r.stdout and r.stderr == ""


@pytest.mark.parametrize("text, words", [
    ("image_width: [640\n", "not valid YAML"),
    ("image_width: 640\nimage_height: 480\n", "missing key 'camera_matrix'"),
    ("camera_name: x\n", "missing key 'image_width'"),
])
def test_doctor_corrupted_camera_yaml_fails_naming_the_file(calibration_dir, text, words):
    (calibration_dir / "camera.yaml").write_text(text)
    r = host("doctor", "--calibration", str(calibration_dir))
    assert r.returncode == 1 and "Traceback" not in r.stderr
    line = line_of(r, "camera.yaml")
    assert line.startswith("FAIL  camera.yaml: ") and str(calibration_dir / "camera.yaml") in line and words in line
    assert line_of(r, "floor.yaml").startswith("ok")  # the other files are still checked


def test_doctor_missing_or_bad_optional_files(calibration_dir, tmp_path):
    (calibration_dir / "markers.yaml").unlink()
    (calibration_dir / "capture.yaml").write_text("width_px: 640\nshutter: fast\n")
    (calibration_dir / "motor.yaml").write_text("kind: something_else\n")
    rows = findings(host("doctor", "--calibration", str(calibration_dir), "--json"))
    assert rows["markers.yaml"]["status"] == "FAIL" and "host calibrate colour" in rows["markers.yaml"]["fix"]
    assert rows["capture.yaml"]["status"] == "FAIL" and "shutter" in rows["capture.yaml"]["message"]
    assert rows["motor.yaml"]["status"] == "FAIL" and "not a motor file" in rows["motor.yaml"]["message"]
    r = host("doctor", "--calibration", str(tmp_path / "nowhere"))
    assert r.returncode == 1 and len(lines(r)) == 1 and "not found" in lines(r)[0]


def test_doctor_capture_settings_that_contradict_the_intrinsics(calibration_dir):
    (calibration_dir / "capture.yaml").write_text("width_px: 1280\nheight_px: 720\n")
    r = host("doctor", "--calibration", str(calibration_dir))
    assert r.returncode == 1
    assert line_of(r, "capture size").startswith("FAIL  capture size: capture.yaml asks for 1280x720 but camera.yaml "
                                                 "is for 640x480")


def test_doctor_image_size_against_the_calibration(calibration_dir, tmp_path):
    wrong = image_folder(tmp_path / "wide", 1280, 720)
    r = host("doctor", "--camera", str(wrong), "--calibration", str(calibration_dir))
    assert r.returncode == 1
    size = line_of(r, "image size")
    assert size.startswith("FAIL  image size: ") and "1280x720" in size and "640x480" in size
    assert line_of(r, f"camera {wrong}").startswith(f"ok    camera {wrong}: a recording: 1280x720")
    assert line_of(r, "exposure") == "ok    exposure: not a live device: exposure n/a"

    video = tmp_path / "right.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 25, (640, 480))
    for k in range(10):
        writer.write(np.full((480, 640, 3), 60 + k, np.uint8))
    writer.release()
    r = host("doctor", "--camera", str(video), "--calibration", str(calibration_dir))
    assert r.returncode == 0, r.stdout
    assert line_of(r, "image size") == "ok    image size: camera frames 640x480 match the calibration"
    assert "640x480, 25 fps nominal" in line_of(r, f"camera {video}")


def test_doctor_measures_a_live_source(tmp_path):
    """A stream URL goes through the live path (reader thread, frame rate measured on arrival)."""
    video = tmp_path / "stream.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, (320, 240))
    for k in range(60):
        writer.write(np.full((240, 320, 3), 80, np.uint8))
    writer.release()
    url = f"file://{video}"
    probe = cv2.VideoCapture(url)
    if not probe.isOpened():
        pytest.skip("this OpenCV build opens no file:// URL")
    probe.release()
    r = host("doctor", "--camera", url, "--seconds", "0.5")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "320x240 at" in line_of(r, f"camera {url}") and "fps measured" in line_of(r, f"camera {url}")
    assert line_of(r, "exposure").startswith("ok    exposure: a stream (URL): exposure n/a")


def test_doctor_with_nothing_to_check_lists_the_ports_and_says_what_to_pass(tmp_path, calibration_dir):
    empty = tmp_path / "empty"
    empty.mkdir()
    r = host("doctor", cwd=empty)
    assert r.returncode == 0 and r.stderr == ""
    assert line_of(r, "ports").split()[0] in ("ok", "warn")
    assert line_of(r, "calibration .").startswith("warn  calibration .: no calibration files")
    assert lines(r)[-1].startswith("pass what to check: --camera SPEC") and "--port PORT" in lines(r)[-1]
    r = host("doctor", cwd=calibration_dir)  # calibration files in .: checked
    assert line_of(r, "camera.yaml").startswith("ok") and line_of(r, "markers.yaml").startswith("ok")


def test_doctor_usage_errors_exit_2():
    r = host("doctor", "--seconds", "0")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and r.stdout == ""
    r = host("doctor", "--frobnicate")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


# -------------------------------------------------------------------- exposure control
class FakeCapture:
    """``get``/``set`` of a VideoCapture whose device honours (or ignores) exposure settings."""

    def __init__(self, auto_settable: bool, exposure_settable: bool) -> None:
        self.props = {cv2.CAP_PROP_AUTO_EXPOSURE: 3.0, cv2.CAP_PROP_EXPOSURE: 156.0}
        self.auto_settable, self.exposure_settable = auto_settable, exposure_settable
        self.sets: list[tuple[int, float]] = []

    def get(self, prop: int) -> float:
        return self.props.get(prop, 0.0)

    def set(self, prop: int, value: float) -> bool:
        self.sets.append((prop, value))
        if prop == cv2.CAP_PROP_AUTO_EXPOSURE and not self.auto_settable:
            return False
        if prop == cv2.CAP_PROP_EXPOSURE and not self.exposure_settable:
            return True  # says yes, changes nothing (common with V4L2 in auto mode)
        self.props[prop] = value
        return True


def test_exposure_lockable_is_ok_and_the_device_setting_is_restored():
    from host.cli.doctor_checks import exposure_control

    cap = FakeCapture(auto_settable=True, exposure_settable=True)
    f = exposure_control(cap, "camera 0")
    assert f.status == "ok" and "can be locked" in f.message and "exposure: 156" in f.message
    assert (cv2.CAP_PROP_AUTO_EXPOSURE, 1.0) in cap.sets  # it did switch auto-exposure off ...
    assert cap.props[cv2.CAP_PROP_AUTO_EXPOSURE] == 3.0  # ... and back on afterwards


def test_exposure_not_lockable_is_a_warning_with_the_fix():
    from host.cli.doctor_checks import exposure_control

    f = exposure_control(FakeCapture(auto_settable=False, exposure_settable=False), "camera 0")
    assert f.status == "warn" and "cannot be switched off" in f.message and "v4l2-ctl" in f.fix
    cap = FakeCapture(auto_settable=True, exposure_settable=False)
    cap.props[cv2.CAP_PROP_EXPOSURE] = 0.0  # the device does not report its exposure
    f = exposure_control(cap, "camera 0")
    assert f.status == "warn" and "does not stick" in f.message


def test_an_unforeseen_error_in_a_check_is_one_fail_line_and_the_rest_still_runs(monkeypatch, capsys,
                                                                                calibration_dir):
    import host.cli.doctor_checks as checks
    from host.cli import main

    def broken(*args, **kwargs):
        raise RuntimeError("driver exploded\nsecond line")

    monkeypatch.setattr(checks, "check_camera", broken)
    assert main(["doctor", "--camera", "0", "--calibration", str(calibration_dir)]) == 1
    out = capsys.readouterr().out.splitlines()
    crashed = [line for line in out if line.startswith("FAIL  camera 0: ")]
    assert crashed == ["FAIL  camera 0: the check itself failed: RuntimeError: driver exploded — fix: report this "
                       "with the output of 'host -vv doctor …'"]
    assert any(line.startswith("ok    camera.yaml: ") for line in out)
