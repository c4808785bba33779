"""Composition: the two ends of the loop (sim or bench) behind the same seams.

The runtime (``host``) never imports ``sim``; this module — part of the CLI — does, and
is the one place where a software camera, a simulated firmware or a plant is wired in.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from host.control import GainSet
from host.estimator import EstimatorConfig, LinearInputModel, StateFeedbackEstimator, VisionEstimator
from host.interfaces import Clock, Link, Pose2D
from host.loop import Estimator, FixedRatePacer, Pacer
from host.model import Actuator, RobotProfile
from host.scenario import Scenario


@dataclass
class LoopEnds:
    """Everything the loop needs that differs between the bench and the sim."""

    clock: Clock
    pacer: Pacer
    estimator: Estimator
    link: Link
    truth_fn: Callable[[float], Pose2D] | None = None
    capture_time_fn: Callable[[], float | None] | None = None
    accepted_in_a_row: Callable[[], int] | None = None
    arrival_wall_fn: Callable[[], float | None] | None = None
    measured_fn: Callable[[], Pose2D | None] | None = None
    rearm: Callable[[], bool] | None = None
    described: dict[str, Any] = field(default_factory=dict)  # for config.yaml
    summary_extras: Callable[[], dict[str, Any]] = lambda: {}
    closers: list[Callable[[], None]] = field(default_factory=list)
    feed: Any = None  # the VisionFeed, when poses come from a camera
    localiser: Any = None  # its Localiser (camera model + markers): recording, live view
    world: Any = None  # the sim world (plant), in the sim

    def close(self) -> None:
        for fn in reversed(self.closers):
            fn()


def nominal_inertia_nu(gains: GainSet, d_m: float) -> np.ndarray:
    m = gains.tde.nominal_inertia
    return np.diag([m[0], m[2] + m[0] * d_m**2])


def estimator_config(scenario: Scenario) -> EstimatorConfig:
    known = {f.name for f in dataclasses.fields(EstimatorConfig)}
    unknown = sorted(set(scenario.estimator) - known)
    if unknown:
        from host.config import ConfigError

        raise ConfigError(f"scenario '{scenario.name}': unknown estimator key '{unknown[0]}' (known: {', '.join(sorted(known))})")
    return EstimatorConfig(**{k: float(v) if isinstance(v, (int, float)) else v for k, v in scenario.estimator.items()})


FIRMWARES = ("ideal", "model", "avr")


def compose_sim(scenario: Scenario, profile: RobotProfile, gains: GainSet, period_s: float,
                feedback: str, seed: int, fault_specs: list[str] | None = None,
                host_actuator: Actuator | None = None, firmware: str | None = None,
                wall_speed: float | None = None) -> LoopEnds:
    """The sim's ends. ``host_actuator`` is the host's drive model (a fitted motor file);
    the plant always runs the profile's true one. ``firmware``: ``ideal`` (the paper's
    ideal drive), ``model`` (the in-process firmware, same bytes as the real one) or
    ``avr`` (the real firmware in simavr); default: the scenario's. ``wall_speed``: pace
    the virtual clock to the wall clock × this factor (None: as fast as it goes)."""
    from host.clock import VirtualClock
    from sim.faults import FaultSchedule
    from sim.world import SimWorld, WorldConfig

    faults = FaultSchedule.parse(list(scenario.sim.get("faults", [])) + list(fault_specs or []))
    world_cfg = dataclasses.replace(WorldConfig.from_scenario(scenario.sim), seed=seed)
    # the clock moves in plant steps, so a firmware (registered first) acts within one step
    clock = VirtualClock(max_step_s=world_cfg.plant_step_s, wall_speed=wall_speed)
    firmware = firmware or scenario.sim.get("firmware", "ideal")
    link, motor_output, described_link, closers, rearm = _attach_firmware(firmware, clock, faults)
    if faults.windows.get("motor_stuck"):
        from sim.faults import StuckMotors

        motor_output = StuckMotors(motor_output, faults, clock)
    world = SimWorld(profile, world_cfg, clock, motor_output)
    described: dict[str, Any] = {"world": world_cfg, "link": described_link,
                                 "faults": {k: [list(w) for w in v] for k, v in faults.windows.items()}}
    ends = LoopEnds(clock, FixedRatePacer(clock, period_s),
                    StateFeedbackEstimator(world.measured_state, profile.geometry.com_offset_m), link,
                    truth_fn=world.plant.pose_at, rearm=rearm, described=described, world=world,
                    closers=closers)
    if feedback == "vision":
        _add_software_camera(ends, scenario, profile, gains, clock, world, seed, faults,
                             host_actuator or profile.actuator)
    elif faults.windows.get("camera_dropout") or faults.windows.get("occlusion"):
        from host.cli import CliError

        raise CliError("camera faults need --feedback vision")
    return ends


def _attach_firmware(kind: str, clock, faults):
    """(link, motor output, description, closers, rearm) for one of :data:`FIRMWARES`."""
    from host.cli import CliError

    if kind not in FIRMWARES:
        raise CliError(f"unknown firmware '{kind}' (choose one of: {', '.join(FIRMWARES)})")
    if kind == "ideal":
        from sim.direct_drive import DirectDrive

        if faults.windows.get("link_cut") or faults.windows.get("board_reset"):
            raise CliError("link faults need a firmware: add --firmware model (or avr)")
        drive = DirectDrive()
        drive.connect()
        drive.arm()  # the simulated robot hurts no one: armed without a prompt
        return drive, drive, "ideal in-process drive (no firmware)", [], None

    from host.link import LinkConfig, ProtocolLink
    from sim.faults import CuttableTransport

    if kind == "model":
        from sim.firmware_model import FirmwareModel

        fw = FirmwareModel(clock)
        described, closers = "in-process firmware model over protocol v1", []
    else:
        from sim.avr import AvrError, AvrFirmware

        try:
            fw = AvrFirmware(clock=clock)
        except AvrError as exc:
            raise CliError(f"--firmware avr: {exc}") from None
        described, closers = f"real firmware in simavr ({fw.elf_path})", [fw.close]
    transport = CuttableTransport(fw.transport, faults, clock) if faults.windows.get("link_cut") else fw.transport
    link = ProtocolLink(transport, LinkConfig(), clock, threaded=False, port_name=f"sim-{kind}")
    for t_reset, _ in faults.windows.get("board_reset", ()):
        if not hasattr(fw, "reset"):
            raise CliError(f"board_reset is not supported with --firmware {kind}")
        _at_time(clock, t_reset, fw.reset)
    link.connect()
    link.arm()  # the simulated robot hurts no one: armed without a prompt
    closers.append(link.close)  # closed in reverse: the link (STOP) before the firmware
    return link, fw, described, closers, _rearm_policy(link)


def _rearm_policy(link) -> Callable[[], bool]:
    """Re-arm after a failsafe or a firmware restart (the sim's equivalent of ``--yes``)."""
    from host.interfaces import LinkError

    seen_resets = [link.stats()["firmware_resets"]]

    def rearm() -> bool:
        try:
            resets = link.stats()["firmware_resets"]
            if resets != seen_resets[0]:
                link.resync()  # a restarted firmware has its default configuration
                seen_resets[0] = resets
            link.arm()
            return True
        except (LinkError, OSError):
            return False

    return rearm


def _at_time(clock, t_s: float, action: Callable[[], None]) -> None:
    done = [False]

    def hook(t_from: float, t_to: float) -> None:
        if not done[0] and t_from < t_s <= t_to:
            done[0] = True
            action()

    clock.on_advance(hook)


def _add_software_camera(ends: LoopEnds, scenario: Scenario, profile: RobotProfile, gains: GainSet,
                         clock, world, seed: int, faults, host_actuator: Actuator) -> None:
    from host.vision.localiser import Localiser
    from sim.camera import SoftwareCamera, load_software_camera_config, webcam_faults, with_webcam_faults
    from sim.faults import FaultyCamera

    cam_path = scenario.sim.get("camera")
    cam_cfg = load_software_camera_config(Path(cam_path) if cam_path else None)
    webcam = scenario.sim.get("webcam")  # a real webcam's faults (sim/camera.py WebcamFaults)
    if webcam:
        from host.cli import CliError

        try:
            cam_cfg = with_webcam_faults(cam_cfg, webcam_faults(webcam), webcam.get("exposure_s"),
                                         webcam.get("drop_probability"))
        except (TypeError, ValueError) as exc:
            raise CliError(f"scenario '{scenario.name}': {exc}") from None
    robot = cam_cfg.markers.robots[0].name
    # SIM_RENDER_PROCESS=1 paints the frames in a second process, as a webcam does on its own
    # hardware (the same pixels). Off by default: on the 2-vCPU machines CI and the benches run on,
    # a busy second vCPU slows the loop's more than the painting it takes (docs/performance.md)
    render_process = os.environ.get("SIM_RENDER_PROCESS", "0") == "1" and (os.cpu_count() or 1) > 1
    camera = SoftwareCamera(cam_cfg, clock, lambda t: {robot: world.plant.pose_at(t)}, seed=seed,
                            render_process=render_process)
    if faults:
        camera = FaultyCamera(camera, faults)
    localiser = Localiser(cam_cfg.camera, cam_cfg.markers)
    est_cfg = estimator_config(scenario)
    feed, estimator = vision_estimator(camera, localiser, robot, host_actuator, profile, gains, est_cfg)
    # the frames the camera itself lost (its drop probability, a fault's dropout): part of the
    # index gaps frames_dropped counts, told apart from frames the loop was too slow to read
    lost_in_camera = lambda: {"frames_lost_in_camera": getattr(getattr(camera, "camera", camera), "frames_dropped", 0)  # noqa: E731
                              + getattr(camera, "frames_withheld", 0)}
    _use_vision(ends, feed, estimator, localiser, est_cfg, lost_in_camera)
    ends.described["camera"] = {"fps": cam_cfg.fps, "latency_s": cam_cfg.latency_s,
                                "noise_sigma_dn": cam_cfg.noise_sigma_dn, "jpeg_quality": cam_cfg.jpeg_quality,
                                "drop_probability": cam_cfg.drop_probability,
                                "distractors": len(cam_cfg.distractors),
                                "webcam_faults": sorted(k for k in (webcam or {}))}
    ends.closers.append(camera.close)


def vision_estimator(camera, localiser, robot: str, actuator: Actuator, profile: RobotProfile, gains: GainSet,  # noqa: ANN001
                     config: EstimatorConfig):
    """(feed, estimator) for poses from ``camera``: the one way the sim, the bench and a replay
    build them (a replay is exact only while they are built alike)."""
    from host.vision_feed import VisionFeed

    feed = VisionFeed(camera, localiser.measure, robot)
    d_m = profile.geometry.com_offset_m
    model = LinearInputModel(actuator, profile.geometry, nominal_inertia_nu(gains, d_m))
    estimator = VisionEstimator(model, d_m, config, feed.poll)
    if hasattr(localiser, "heading_fn"):
        # one disc hidden: the position comes from the other along the estimator's heading
        localiser.heading_fn = lambda name, t_s: estimator.heading_at(t_s) if name == robot else None
    return feed, estimator


def _use_vision(ends: LoopEnds, feed, estimator: VisionEstimator, localiser, est_cfg: EstimatorConfig,
                more_stats: Callable[[], dict[str, Any]] = lambda: {}) -> None:
    """Poses from a camera: the loop's estimator, its timing probes and the frame statistics.
    ``more_stats()`` extends the summary."""
    ends.estimator, ends.feed, ends.localiser = estimator, feed, localiser
    ends.capture_time_fn = lambda: feed.stats.last_capture_time_s
    ends.accepted_in_a_row = lambda: estimator.accepted_in_a_row
    ends.arrival_wall_fn = lambda: feed.stats.last_arrival_wall_s
    ends.measured_fn = lambda: feed.last_measurement.pose if feed.last_measurement else None
    ends.described["estimator"] = est_cfg

    def extras() -> dict[str, Any]:
        st = feed.stats
        # frames_dropped: every frame the loop never saw (the source's index gaps)
        return {"frames": st.frames, "frames_dropped": st.dropped,
                "frames_not_found": st.not_found, "vision_ms_p50": st.processing_ms.percentile(50),
                "vision_ms_p99": st.processing_ms.percentile(99), "estimator": dict(estimator.stats), **more_stats()}

    ends.summary_extras = extras


# ------------------------------------------------------------------------------ the bench
CALIBRATION_FILES = {
    "camera.yaml": "host calibrate intrinsics … -o DIR/camera.yaml",
    "floor.yaml": "host calibrate floor … -o DIR/floor.yaml",
    "markers.yaml": "host calibrate colour --markers … -o DIR/markers.yaml",
}
OPTIONAL_FILES = ("motor.yaml", "capture.yaml")  # host calibrate motor; camera settings


class RealTimeReplay:
    """A recorded video or image sequence played back like a live camera, on the wall clock.

    Frames are released at their own timestamps and stamped on the loop clock, so the bench
    path (threads, failsafe, latency) runs exactly as with a webcam: the replay tests use it.
    """

    def __init__(self, source, clock: Clock, capture_delay_s: float) -> None:
        self.source, self.clock, self.capture_delay_s = source, clock, capture_delay_s
        self._t0: float | None = None
        self._pending = None  # the next frame, until its release time

    def read(self, timeout_s: float = 1.0):
        from host.interfaces import Frame

        if self._pending is None:
            self._pending = self.source.read(timeout_s)  # raises EndOfStream at the end
            if self._pending is None:
                return None
            if self._t0 is None:
                self._t0 = self.clock.now_s() - self._pending.capture_time_s
        frame = self._pending
        release = self._t0 + frame.capture_time_s + self.capture_delay_s
        wait = release - self.clock.now_s()
        if wait > timeout_s:
            self.clock.sleep_until(self.clock.now_s() + max(0.0, timeout_s))
            return None
        self.clock.sleep_until(release)
        self._pending = None
        return Frame(frame.image, self._t0 + frame.capture_time_s, frame.index, self.clock.now_s(), frame.truth)

    def close(self) -> None:
        self.source.close()


def _bench_files(folder: Path) -> dict[str, Path]:
    from host.cli import CliError

    if not folder.is_dir():
        raise CliError(f"calibration folder '{folder}' not found: make it with the 'host calibrate' commands "
                       "(docs/calibration.md), or pass --calibration DIR")
    files = {}
    for name, how in CALIBRATION_FILES.items():
        path = folder / name
        if not path.is_file():
            raise CliError(f"'{path}' is missing: make it with '{how}'")
        files[name] = path
    for name in OPTIONAL_FILES:
        if (folder / name).is_file():
            files[name] = folder / name
    return files


def _capture_config(path: Path | None):
    from host.config import from_mapping, load_yaml
    from host.vision.sources import CameraSourceConfig

    if path is None:
        return CameraSourceConfig()
    data = {k: v for k, v in load_yaml(path).items() if k not in ("format", "version")}
    return from_mapping(CameraSourceConfig, data, str(path))


def compose_bench(camera_spec: str, port: str, calibration_dir: str, scenario: Scenario,
                  profile: RobotProfile, gains: GainSet, host_actuator: Actuator,
                  confirm: Callable[[str], bool], baud: Optional[int] = None) -> LoopEnds:
    """The bench: a camera (device, stream, or a recording replayed in real time), the
    calibration files, and the firmware on a serial port or socket:// URL.

    ``confirm(question)`` asks the user (or answers yes for ``--yes``): arming, re-arming.
    ``baud``: the serial rate (the firmware's FW_BAUD; None = the link's default).
    """
    from host.clock import WallClock
    from host.interfaces import LinkError
    from host.link import LinkConfig, open_link
    from host.loop import FramePacer
    from host.vision.localiser import load_localiser
    from host.vision.sources import open_camera

    files = _bench_files(Path(calibration_dir))
    localiser = load_localiser(files["camera.yaml"], files["floor.yaml"], files["markers.yaml"])
    capture = _capture_config(files.get("capture.yaml"))
    clock = WallClock()
    live = camera_spec.isdigit() or "://" in camera_spec
    camera = open_camera(camera_spec, capture, clock)
    if not live:
        camera = RealTimeReplay(camera, clock, capture.capture_delay_s)
    closers: list[Callable[[], None]] = [camera.close]
    try:
        link = open_link(port, LinkConfig() if baud is None else LinkConfig(baudrate=baud), clock, threaded=True)
    except BaseException:
        camera.close()
        raise
    closers.append(link.close)
    info = link.connect()
    robot = localiser.markers.robots[0].name if hasattr(localiser, "markers") else "robot"
    est_cfg = estimator_config(scenario)
    feed, estimator = vision_estimator(camera, localiser, robot, host_actuator, profile, gains, est_cfg)
    if not confirm(f"firmware {info.firmware_version} on {port} ({info.board}), failsafe "
                   f"{info.failsafe_timeout_ms} ms. Arm the motors and start?"):
        for fn in reversed(closers):
            fn()
        from host.cli import CliError

        raise CliError("not armed: nothing moved (answer y, or pass --yes)")
    link.arm()
    seen_resets = [link.stats()["firmware_resets"]]

    def rearm() -> bool:
        if not confirm("the firmware stopped the motors (failsafe or restart). Re-arm?"):
            return False
        try:
            if link.stats()["firmware_resets"] != seen_resets[0]:
                link.resync()
                seen_resets[0] = link.stats()["firmware_resets"]
            link.arm()
            return True
        except (LinkError, OSError):
            return False

    ends = LoopEnds(clock, FramePacer(feed.wait_frame), estimator, link, rearm=rearm, closers=closers,
                    described={"camera": camera_spec, "port": port, "firmware": info.firmware_version,
                               "calibration": {k: str(v) for k, v in files.items()}})
    _use_vision(ends, feed, estimator, localiser, est_cfg, lambda: {"link": _plain_stats(link.stats())})
    return ends


def _plain_stats(stats: dict[str, Any]) -> dict[str, Any]:
    return {k: (dict(v) if isinstance(v, dict) else v) for k, v in stats.items()}


# ------------------------------------------------------------------------------ replay
def compose_replay(spec, recording, steps: dict[str, np.ndarray], estimator_settings: dict[str, Any] | None,  # noqa: ANN001
                   wall_speed: float | None = None) -> LoopEnds:
    """The ends of an offline replay (``host replay --control``): the recorded frames handed
    over when the run took them, the loop ticking at the logged times, a link that answers
    as the run's firmware did. ``spec`` is the run's :class:`host.cli.run.RunSpec`."""
    from host.clock import VirtualClock
    from host.config import from_mapping
    from host.replay import LoggedLink, LoggedPacer, RecordedCamera, logged_truth
    from host.vision.localiser import load_localiser

    t0 = recording.meta.get("loop_t0_s")
    if t0 is None:
        from host.cli import CliError

        raise CliError("the recording was not closed, so the loop's start time is unknown: "
                       "--control cannot line the frames up with the steps (the vision replay still works)")
    clock = VirtualClock(start_s=float(t0), wall_speed=wall_speed)
    localiser = load_localiser(*recording.calibration_files())
    pacer = LoggedPacer(clock, float(t0), steps["t_s"], spec.duration_s)
    camera = RecordedCamera(recording, pacer.next_step_s)
    est_cfg = (from_mapping(EstimatorConfig, estimator_settings, "config.yaml: estimator") if estimator_settings
               else estimator_config(spec.scenario))
    feed, estimator = vision_estimator(camera, localiser, str(recording.meta.get("robot", "robot")),
                                       spec.host_actuator, spec.profile, spec.gains, est_cfg)
    ends = LoopEnds(clock, pacer, estimator, LoggedLink(clock, float(t0), steps),
                    truth_fn=logged_truth(float(t0), steps), closers=[camera.close],
                    described={"replay_of": str(recording.folder)})
    _use_vision(ends, feed, estimator, localiser, est_cfg)
    return ends
