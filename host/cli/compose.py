"""Composition: the two ends of the loop (sim or bench) behind the same seams.

The runtime (``host``) never imports ``sim``; this module — part of the CLI — does, and
is the one place where a software camera, a simulated firmware or a plant is wired in.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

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
    rearm: Callable[[], bool] | None = None
    described: dict[str, Any] = field(default_factory=dict)  # for config.yaml
    summary_extras: Callable[[], dict[str, Any]] = lambda: {}
    closers: list[Callable[[], None]] = field(default_factory=list)
    feed: Any = None  # the VisionFeed, when poses come from a camera
    world: Any = None  # the sim world (plant), in the sim

    def close(self) -> None:
        for fn in reversed(self.closers):
            fn()


def nominal_inertia_nu(gains: GainSet, d_m: float) -> np.ndarray:
    m = gains.tde.nominal_inertia
    return np.diag([m[0], m[2] + m[0] * d_m**2])


def estimator_config(scenario: Scenario, camera_fps: float) -> EstimatorConfig:
    known = {f.name for f in dataclasses.fields(EstimatorConfig)}
    unknown = sorted(set(scenario.estimator) - known)
    if unknown:
        from host.config import ConfigError

        raise ConfigError(f"scenario '{scenario.name}': unknown estimator key '{unknown[0]}' (known: {', '.join(sorted(known))})")
    return EstimatorConfig(**{k: float(v) if isinstance(v, (int, float)) else v for k, v in scenario.estimator.items()})


FIRMWARES = ("ideal", "model", "avr")


def compose_sim(scenario: Scenario, profile: RobotProfile, gains: GainSet, period_s: float,
                feedback: str, seed: int, fault_specs: list[str] | None = None,
                host_actuator: Actuator | None = None, firmware: str | None = None) -> LoopEnds:
    """The sim's ends. ``host_actuator`` is the host's drive model (a fitted motor file);
    the plant always runs the profile's true one. ``firmware``: ``ideal`` (the paper's
    ideal drive), ``model`` (the in-process firmware, same bytes as the real one) or
    ``avr`` (the real firmware in simavr); default: the scenario's."""
    from host.clock import VirtualClock
    from sim.faults import FaultSchedule
    from sim.world import SimWorld, WorldConfig

    faults = FaultSchedule.parse(list(scenario.sim.get("faults", [])) + list(fault_specs or []))
    world_cfg = dataclasses.replace(WorldConfig.from_scenario(scenario.sim), seed=seed)
    # the clock moves in plant steps, so a firmware (registered first) acts within one step
    clock = VirtualClock(max_step_s=world_cfg.plant_step_s)
    firmware = firmware or scenario.sim.get("firmware", "ideal")
    link, motor_output, described_link, closers, rearm = _attach_firmware(firmware, clock, faults)
    world = SimWorld(profile, world_cfg, clock, motor_output)
    described: dict[str, Any] = {"world": world_cfg, "link": described_link,
                                 "faults": {k: [list(w) for w in v] for k, v in faults.windows.items()}}
    ends = LoopEnds(clock, FixedRatePacer(clock, period_s),
                    StateFeedbackEstimator(world.true_state, profile.geometry.com_offset_m), link,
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
    from host.vision_feed import VisionFeed
    from sim.camera import SoftwareCamera, load_software_camera_config
    from sim.faults import FaultyCamera

    cam_path = scenario.sim.get("camera")
    cam_cfg = load_software_camera_config(Path(cam_path) if cam_path else None)
    robot = cam_cfg.markers.robots[0].name
    camera = SoftwareCamera(cam_cfg, clock, lambda t: {robot: world.plant.pose_at(t)}, seed=seed)
    if faults:
        camera = FaultyCamera(camera, faults)
    localiser = Localiser(cam_cfg.camera, cam_cfg.markers)
    feed = VisionFeed(camera, localiser.measure, robot)
    est_cfg = estimator_config(scenario, cam_cfg.fps)
    model = LinearInputModel(host_actuator, profile.geometry,
                             nominal_inertia_nu(gains, profile.geometry.com_offset_m))
    estimator = VisionEstimator(model, profile.geometry.com_offset_m, est_cfg, feed.poll)
    ends.estimator = estimator
    ends.feed = feed
    ends.capture_time_fn = lambda: feed.stats.last_capture_time_s
    ends.accepted_in_a_row = lambda: estimator.accepted_in_a_row
    ends.arrival_wall_fn = lambda: feed.stats.last_arrival_wall_s
    ends.described["camera"] = {"fps": cam_cfg.fps, "latency_s": cam_cfg.latency_s,
                                "noise_sigma_dn": cam_cfg.noise_sigma_dn, "jpeg_quality": cam_cfg.jpeg_quality,
                                "drop_probability": cam_cfg.drop_probability,
                                "distractors": len(cam_cfg.distractors)}
    ends.described["estimator"] = est_cfg

    def extras() -> dict[str, Any]:
        st = feed.stats
        proc = np.asarray(st.processing_ms) if st.processing_ms else np.zeros(1)
        lost_in_camera = getattr(camera, "frames_dropped", 0) + getattr(camera, "frames_withheld", 0)
        return {"frames": st.frames, "frames_dropped": st.dropped + lost_in_camera,
                "frames_not_found": st.not_found, "vision_ms_p50": float(np.percentile(proc, 50)),
                "vision_ms_p99": float(np.percentile(proc, 99)), "estimator": dict(estimator.stats)}

    ends.summary_extras = extras
    ends.closers.append(camera.close)
