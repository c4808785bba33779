"""The bench checks of ``host doctor``: camera, serial port and firmware, calibration folder.

Each check returns :class:`Finding` records (``ok``, ``warn`` or ``FAIL``, a plain-words
message, and what to do about it); nothing here prints. The checks reuse the loaders and
openers of a bench run (``open_camera``, ``open_link``, the calibration file loaders), so a
file or device that passes here is read the same way by ``host run``.
"""

from __future__ import annotations

import contextlib
import glob
import logging
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Optional

log = logging.getLogger(__name__)

OK, WARN, FAIL = "ok", "warn", "FAIL"
REQUIRED_FILES = ("camera.yaml", "floor.yaml", "markers.yaml")


@dataclass(frozen=True)
class Finding:
    """One line of the doctor's report."""

    check: str  # what was checked, e.g. "camera 0", "port /dev/ttyUSB0", "camera.yaml"
    status: str  # OK, WARN or FAIL
    message: str  # what was found, in plain words
    fix: Optional[str] = None  # what to do (warn and FAIL)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


# ---------------------------------------------------------------------------- ports
def check_ports_listed() -> list[Finding]:
    """The USB serial ports of this computer (what to pass as ``--port``)."""
    from host.cli.ports import NO_PORTS_HINT
    from host.cli.serial_ports import list_serial_ports

    usb = [p for p in list_serial_ports() if p.is_usb]
    if not usb:
        return [Finding("ports", WARN, "no USB serial ports found", NO_PORTS_HINT)]
    listed = "; ".join(f"{p.device} ({p.board_guess})" for p in usb)
    return [Finding("ports", OK, f"{len(usb)} USB serial port{'s' if len(usb) > 1 else ''}: {listed}",
                    f"check the robot with --port {usb[0].device} ('host ports --probe' asks each for its banner)")]


# ----------------------------------------------------------------------- calibration
@dataclass
class CalibrationResult:
    """The findings, and what the other checks need from a loadable folder."""

    findings: list[Finding] = field(default_factory=list)
    intrinsics: Any = None  # CameraIntrinsics, when camera.yaml loaded
    capture: Any = None  # CameraSourceConfig from capture.yaml (None: absent or unreadable)


def check_calibration(folder: Path, explicit: bool = True) -> CalibrationResult:
    """camera.yaml, floor.yaml, markers.yaml present and loadable; motor.yaml and capture.yaml
    loadable when present. ``explicit=False`` (the folder was not asked for, only looked at):
    a folder without any calibration file is a warning, not a failure."""
    from host.cli.compose import CALIBRATION_FILES, _capture_config
    from host.model import load_motor_fit, load_profile
    from host.vision.geometry import CameraIntrinsics, FloorPose
    from host.vision.marker import MarkerSet

    result = CalibrationResult()
    add = result.findings.append
    if not folder.is_dir():
        add(Finding(f"calibration {folder}", FAIL, f"folder '{folder}' not found",
                    "make it with the 'host calibrate' commands (docs/calibration.md), or pass the right --calibration DIR"))
        return result
    if not explicit and not any((folder / name).is_file() for name in REQUIRED_FILES):
        add(Finding(f"calibration {folder}", WARN, f"no calibration files in '{folder}'",
                    "pass --calibration DIR (the folder with camera.yaml, floor.yaml, markers.yaml)"))
        return result

    def load(name: str, loader, describe) -> Any:
        path = folder / name
        if not path.is_file():
            add(Finding(name, FAIL, f"'{path}' is missing", f"make it with '{CALIBRATION_FILES[name]}'"))
            return None
        try:
            value = loader(path)
        except (ValueError, OSError, KeyError, TypeError) as exc:
            add(Finding(name, FAIL, _one_line(exc)))
            return None
        add(Finding(name, OK, describe(value)))
        return value

    result.intrinsics = load("camera.yaml", CameraIntrinsics.load,
                             lambda k: f"intrinsics for {k.width_px}x{k.height_px}, fx {k.fx_px:.0f} px, "
                                       f"fy {k.fy_px:.0f} px")
    load("floor.yaml", FloorPose.load,
         lambda f: f"floor pose: camera {float(f.camera_position_m[2]):.2f} m above the floor"
                   + (f", reprojection error {f.reprojection_error_mm:.1f} mm" if f.reprojection_error_mm is not None else ""))
    load("markers.yaml", MarkerSet.load,
         lambda m: f"{len(m.robots)} marker{'s' if len(m.robots) > 1 else ''}: "
                   + ", ".join(f"{r.name} ({'front + rear patch' if r.rear else 'one patch, position only'})"
                               for r in m.robots))

    motor = folder / "motor.yaml"
    if not motor.is_file():
        add(Finding("motor.yaml", WARN, "absent (optional, recommended): host run would use the robot profile's "
                    "drive model", f"fit it: host calibrate motor --camera … --port … --calibration {folder} "
                    f"-o {motor}"))
    else:
        try:
            fitted = load_motor_fit(str(motor), load_profile("bench").actuator).motor
            add(Finding("motor.yaml", OK, f"fitted drive model: k_e {fitted.back_emf_v_s_per_rad:.3g} V·s/rad, "
                        f"R {fitted.resistance_ohm:.3g} Ω, bridge drop {fitted.driver_drop_v:.2g} V "
                        f"(host run uses it with --motor {motor})"))
        except (ValueError, OSError, KeyError, TypeError) as exc:
            add(Finding("motor.yaml", FAIL, _one_line(exc)))

    capture = folder / "capture.yaml"
    if not capture.is_file():
        add(Finding("capture.yaml", OK, "absent (optional): the camera keeps its own settings"))
    else:
        try:
            cfg = _capture_config(capture)
        except (ValueError, OSError, KeyError, TypeError) as exc:
            add(Finding("capture.yaml", FAIL, _one_line(exc)))
        else:
            result.capture = cfg
            set_keys = {k: v for k, v in asdict(cfg).items() if v != getattr(type(cfg)(), k)}
            add(Finding("capture.yaml", OK, "camera settings: " + (
                ", ".join(f"{k} {v}" for k, v in set_keys.items()) if set_keys else "the defaults")))
            k = result.intrinsics
            if k is not None and cfg.width_px and cfg.height_px and (cfg.width_px, cfg.height_px) != (k.width_px, k.height_px):
                add(Finding("capture size", FAIL,
                            f"capture.yaml asks for {cfg.width_px}x{cfg.height_px} but camera.yaml is for "
                            f"{k.width_px}x{k.height_px}",
                            f"set width_px/height_px to {k.width_px}/{k.height_px}, or recalibrate at the new size"))
    return result


def check_image_size(intrinsics: Any, reading: "CameraReading") -> Finding:
    """The camera delivers the resolution the intrinsics were calibrated at."""
    try:
        intrinsics.check_image_size(reading.width_px, reading.height_px, f"camera {reading.spec}")
    except ValueError as exc:
        return Finding("image size", FAIL, _one_line(exc))
    return Finding("image size", OK, f"camera frames {reading.width_px}x{reading.height_px} match the calibration")


# --------------------------------------------------------------------------- camera
@dataclass(frozen=True)
class CameraReading:
    """What the camera delivered during the check."""

    spec: str
    live: bool
    width_px: int
    height_px: int
    frames: int
    fps: Optional[float]  # measured (live) or the file's nominal rate


@contextlib.contextmanager
def _quiet_opencv() -> Iterator[None]:
    """OpenCV prints its own warnings on stderr when a device does not open: the finding says it."""
    import cv2

    logging_api = getattr(getattr(cv2, "utils", None), "logging", None)
    if logging_api is None:
        yield
        return
    before = logging_api.getLogLevel()
    logging_api.setLogLevel(logging_api.LOG_LEVEL_ERROR)
    try:
        yield
    finally:
        logging_api.setLogLevel(before)


def _video_devices() -> list[str]:
    return sorted(glob.glob("/dev/video*"))


def check_camera(spec: str, capture: Any = None, seconds: float = 1.5) -> tuple[list[Finding], Optional[CameraReading]]:
    """Open the camera as ``host run`` does, read frames for ``seconds``, measure the frame rate
    and resolution; on a capture device, whether exposure can be locked."""
    from host.clock import WallClock
    from host.interfaces import EndOfStream
    from host.vision.sources import CameraSourceConfig, CameraSourceError, open_camera

    cfg = capture or CameraSourceConfig()
    live = spec.isdigit() or "://" in spec
    name = f"camera {spec}"
    with _quiet_opencv():
        try:
            camera = open_camera(spec, cfg, WallClock())
        except (CameraSourceError, OSError, ValueError) as exc:
            fix = None
            if spec.isdigit():
                devices = _video_devices()
                fix = (f"capture devices here: {', '.join(devices)} (--camera N for /dev/videoN)" if devices
                       else "this computer has no capture device (/dev/video*): plug the webcam in, "
                            "or pass a video file or an image folder")
            return [Finding(name, FAIL, _one_line(exc), fix)], None
        findings: list[Finding] = []
        try:
            first_timeout = 3.0 if live else 1.0
            try:
                first = camera.read(timeout_s=first_timeout)
            except (EndOfStream, CameraSourceError, OSError) as exc:
                return [Finding(name, FAIL, _one_line(exc))], None
            if first is None:
                return [Finding(name, FAIL, f"opened, but no frame came in {first_timeout:g} s",
                                "close other programs using it (a browser, a video call), or lower the resolution "
                                "in capture.yaml")], None
            frames = [first]
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end and (live or len(frames) < 60):
                try:
                    frame = camera.read(timeout_s=0.5)
                except (EndOfStream, CameraSourceError, OSError):
                    break
                if frame is not None:
                    frames.append(frame)
            for msg in getattr(camera, "unsupported", []):
                findings.append(Finding("camera setting", WARN, msg,
                                        "set it with the camera's own tool (v4l2-ctl, guvcview) or drop it from capture.yaml"))
            nominal = getattr(camera, "fps", None)
        finally:
            camera.close()
        images = [f.image for f in frames]
        height, width = images[0].shape[:2]
        sizes = {im.shape[:2] for im in images}
        if live:
            span = frames[-1].capture_time_s - frames[0].capture_time_s
            fps = (len(frames) - 1) / span if len(frames) > 1 and span > 0 else None
        else:
            fps = float(nominal) if nominal else None
        reading = CameraReading(spec, live, int(width), int(height), len(frames), fps)
        findings.insert(0, _camera_finding(name, reading, cfg, float(images[-1].mean())))
        if len(sizes) > 1:
            findings.append(Finding(name, FAIL, f"frames of different sizes: "
                                    f"{', '.join(f'{w}x{h}' for h, w in sorted(sizes))}",
                                    "use images of one resolution (the one the camera was calibrated at)"))
        findings.append(_exposure_finding(spec))
    return findings, reading


def _camera_finding(name: str, r: CameraReading, cfg: Any, mean_level: float) -> Finding:
    if not r.live:
        rate = f"{r.fps:g} fps nominal" if r.fps else "no frame rate in the file"
        return Finding(name, OK, f"a recording: {r.width_px}x{r.height_px}, {rate} (host run replays it in real time)")
    if r.fps is None:
        return Finding(name, WARN, f"{r.width_px}x{r.height_px}, but only {r.frames} frame in the measurement",
                       "the camera is very slow or stalls: try fourcc: MJPG or a lower resolution in capture.yaml")
    text = f"{r.width_px}x{r.height_px} at {r.fps:.1f} fps measured ({r.frames} frames)"
    if mean_level < 8:
        return Finding(name, WARN, f"{text}, but the picture is almost black (mean level {mean_level:.0f}/255)",
                       "remove the lens cap, light the table, or raise the exposure")
    wanted = getattr(cfg, "fps", None)
    if wanted and r.fps < 0.8 * wanted:
        return Finding(name, WARN, f"{text}, capture.yaml asks for {wanted:g} fps",
                       "most USB webcams need fourcc: MJPG for 30 fps above 640x480, and enough light "
                       "(auto-exposure lowers the rate in the dark)")
    if r.fps < 15:
        return Finding(name, WARN, f"{text}: slow for a 30 Hz control loop",
                       "lower the resolution or use fourcc: MJPG in capture.yaml, and light the table")
    return Finding(name, OK, text)


def _exposure_finding(spec: str) -> Finding:
    if "://" in spec:
        return Finding("exposure", OK, "a stream (URL): exposure n/a here (lock it on the camera itself)")
    if not spec.isdigit():
        return Finding("exposure", OK, "not a live device: exposure n/a")
    import cv2

    cap = cv2.VideoCapture(int(spec))
    try:
        if not cap.isOpened():
            return Finding("exposure", WARN, f"camera {spec} could not be reopened to try the exposure control",
                           "run the doctor again once no other program uses the camera")
        return exposure_control(cap, f"camera {spec}")
    finally:
        cap.release()


def exposure_control(cap: Any, name: str) -> Finding:
    """Can auto-exposure be switched off and an exposure value set (read back) on ``cap``
    (an OpenCV ``VideoCapture``)? The device's own setting is restored afterwards."""
    import cv2

    auto_prop, exp_prop = cv2.CAP_PROP_AUTO_EXPOSURE, cv2.CAP_PROP_EXPOSURE
    auto_before, exp_before = cap.get(auto_prop), cap.get(exp_prop)
    manual = None
    try:
        for value in (1.0, 0.25):  # V4L2: 1 = manual (3 = auto); DirectShow: 0.25 = manual (0.75 = auto)
            if cap.set(auto_prop, value) and abs(cap.get(auto_prop) - value) < 1e-3:
                manual = value
                break
        if manual is None:
            return Finding("exposure", WARN, f"{name}: auto-exposure cannot be switched off through OpenCV "
                           f"(it reads back {cap.get(auto_prop):g})",
                           "lock it with the camera's own tool before colour calibration: "
                           "v4l2-ctl -d /dev/videoN -c auto_exposure=1 (or guvcview)")
        target = exp_before if exp_before > 0 else 100.0
        ok = cap.set(exp_prop, target)
        got = cap.get(exp_prop)
        if ok and abs(got - target) <= max(1e-3, 0.02 * abs(target)):
            return Finding("exposure", OK, f"{name}: exposure can be locked (auto off reads back {manual:g}, "
                           f"exposure {target:g} reads back {got:g}); capture.yaml: lock_exposure: true, "
                           f"exposure: {got:g}")
        return Finding("exposure", WARN, f"{name}: auto-exposure goes off, but the exposure value does not stick "
                       f"(set {target:g}, reads back {got:g})",
                       "set it with the camera's own tool: v4l2-ctl -d /dev/videoN -c exposure_time_absolute=N")
    finally:
        if manual is not None:
            if exp_before > 0:
                cap.set(exp_prop, exp_before)
            if auto_before > 0:
                cap.set(auto_prop, auto_before)


# ---------------------------------------------------------------------- port/firmware
def check_port(port_url: str, baud: Optional[int] = None) -> list[Finding]:
    """Open the port as ``host run`` does (banner, protocol version, configuration, STOP), read
    telemetry, and close the link (STOP again): the robot is left DISARMED. No banner but bytes
    that never make a frame is a baud rate mismatch: the finding names the rate that answers."""
    from host.clock import WallClock
    from host.interfaces import LinkError
    from host.link import LinkConfig, open_link
    from host.link import protocol as P

    name = f"port {port_url}"
    if "://" not in port_url and not Path(port_url).exists():
        from host.cli.serial_ports import list_serial_ports

        usb = [p.device for p in list_serial_ports() if p.is_usb]
        fix = (f"the USB serial ports here are {', '.join(usb)} ('host ports --probe' says which one is the robot)"
               if usb else "this computer lists no USB serial port: plug the robot in with a data USB cable, "
                           "then 'host ports' shows its port")
        return [Finding(name, FAIL, f"serial port {port_url} not found", fix)]
    config = LinkConfig() if baud is None else LinkConfig(baudrate=baud)
    try:
        link = open_link(port_url, config, WallClock(), threaded=True)
    except (LinkError, OSError, ValueError) as exc:
        if "no banner" in str(exc):
            from host.link.baud import find_baud, listen, mismatch_message

            try:
                heard = listen(port_url, config.baudrate)
                if heard.garbage:
                    found = find_baud(port_url, config.baudrate)
                    fix = (f"host doctor --port {port_url} --baud {found.baud}" if found is not None
                           else "check FW_BAUD of the firmware build (docs/bench.md, Baud rate)")
                    return [Finding(name, FAIL, mismatch_message(port_url, heard, found), fix)]
            except OSError:
                pass
        return [Finding(name, FAIL, _one_line(exc))]
    try:
        info = link.connect()
        banner = link.info  # the INFO the handshake read: the state before its STOP
        telemetry = link.request_telemetry()
    except (LinkError, OSError) as exc:
        return [Finding(name, FAIL, _one_line(exc))]
    finally:
        link.close()  # STOP, then the port is released

    assert banner is not None
    findings = [Finding(name, OK, f"tde-robot firmware {info.firmware_version} on {info.board} "
                        f"({P.DRIVERS.get(banner.driver, '?')} driver), protocol v{info.protocol_version} "
                        f"(this host speaks v{P.PROTOCOL_VERSION})")]
    findings.append(_state_finding(banner.state, banner.reset_cause, telemetry))
    findings.append(Finding("failsafe", OK, f"the firmware stops the motors {info.failsafe_timeout_ms} ms after "
                            "the last command (configured on connect)"))
    if telemetry is None:
        findings.append(Finding("battery", WARN, "no telemetry in reply to GET_TELEMETRY: battery voltage unknown",
                                "check the link ('host bench link --port …')"))
    elif telemetry.battery_v < 0.5:
        findings.append(Finding("battery", WARN, f"{telemetry.battery_v:.2f} V on A0: no battery reading",
                                "wire the battery divider to A0 (docs/bench.md, Battery voltage), "
                                "or switch the motor battery on"))
    else:
        findings.append(Finding("battery", OK, f"{telemetry.battery_v:.2f} V (telemetry)"))
    return findings


def _state_finding(state_at_connect: int, reset_cause: int, telemetry: Any) -> Finding:
    """The state the firmware was in when the host connected, and that STOP left it DISARMED."""
    from host.cli.serial_ports import STATE_NAMES
    from host.interfaces import FirmwareState

    found = STATE_NAMES.get(state_at_connect, f"state {state_at_connect}")
    if telemetry is not None and (telemetry.state != FirmwareState.DISARMED
                                  or telemetry.duty.right != 0 or telemetry.duty.left != 0):
        return Finding("firmware state", FAIL, f"{telemetry.state.name} with duty ({telemetry.duty.right:g}, "
                       f"{telemetry.duty.left:g}) after STOP: the firmware does not disarm",
                       "reflash the firmware (make -C firmware flash PORT=…)")
    after = "DISARMED after STOP, motors off" if telemetry is not None else "STOP acknowledged"
    if state_at_connect == 0:
        return Finding("firmware state", OK, f"DISARMED when the host connected; {after}")
    if state_at_connect == 3 and reset_cause & 0x08:
        return Finding("firmware state", WARN, f"FAULT when the host connected: the firmware's own watchdog reset "
                       f"the board (cause 0x{reset_cause:02x}: its main loop stopped for 120 ms), cleared by STOP; "
                       f"{after}", "if it happens again, note what the robot was doing and report it with the run log")
    if state_at_connect == 1:
        return Finding("firmware state", FAIL, f"ARMED when the host connected: another program was driving "
                       f"the robot; {after}", "close the other program before a run")
    if state_at_connect == 2:
        return Finding("firmware state", WARN, f"FAILSAFE when the host connected (a host stopped sending while "
                       f"armed); {after}", "nothing to do if that was a previous run; "
                       "otherwise look for another program on the port")
    return Finding("firmware state", WARN, f"{found} when the host connected (reset cause 0x{reset_cause:02x}: "
                   f"low battery?); {after}", "check the battery voltage and the motor wiring (docs/bench.md)")


# ------------------------------------------------------------------------- all of it
def run_checks(camera: Optional[str], port: Optional[str], calibration: Optional[str],
               seconds: float = 1.5, baud: Optional[int] = None) -> Iterator[Finding]:
    """Every check there is input for, in order: calibration (its capture.yaml configures the
    camera), camera, image size, port. With no input at all: the ports, and the calibration
    files in the current folder if there are any."""
    nothing = camera is None and port is None and calibration is None
    if nothing:
        yield from _guarded("ports", check_ports_listed)
    cal = CalibrationResult()
    if calibration is not None or nothing:
        folder = Path(calibration or ".")
        try:
            cal = check_calibration(folder, explicit=not nothing)
        except Exception as exc:  # noqa: BLE001 - the doctor reports, it does not crash
            cal.findings.append(_unforeseen(f"calibration {folder}", exc))
        yield from cal.findings
    if camera is not None:
        try:
            findings, reading = check_camera(camera, cal.capture, seconds)
        except Exception as exc:  # noqa: BLE001
            findings, reading = [_unforeseen(f"camera {camera}", exc)], None
        yield from findings
        if reading is not None and cal.intrinsics is not None:
            yield check_image_size(cal.intrinsics, reading)
    if port is not None:
        yield from _guarded(f"port {port}", lambda: check_port(port, baud))


def _guarded(check: str, run: Callable[[], list[Finding]]) -> list[Finding]:
    try:
        return run()
    except Exception as exc:  # noqa: BLE001 - the doctor reports, it does not crash
        return [_unforeseen(check, exc)]


def _unforeseen(check: str, exc: Exception) -> Finding:
    """An error a check did not foresee: one FAIL line, not a traceback (``host -vv doctor`` logs it)."""
    log.debug("%s: check failed", check, exc_info=True)
    return Finding(check, FAIL, f"the check itself failed: {type(exc).__name__}: {_one_line(exc)}",
                   "report this with the output of 'host -vv doctor …'")
