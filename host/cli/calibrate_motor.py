"""``host calibrate motor``: fit the drive model from PWM step tests (calibration/motor.py).

    host calibrate motor --camera 0 --port /dev/ttyUSB0 --calibration DIR -o motor.yaml
    host calibrate motor --sim [--feedback vision|state] -o motor.yaml --json

On the bench the robot drives straight forward and back at six duties, ~1 m of table in all:
give it room. In the sim the same procedure runs against the plant, and the summary also
reports the plant's own (effective) values so the fit can be judged.
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from host.cli.serial_ports import add_baud_argument

    p.add_argument("--sim", action="store_true", help="run the step tests on the simulated robot")
    p.add_argument("--camera", help="bench camera (device index, file or URL)")
    p.add_argument("--port", help="bench link (serial device or socket:// URL)")
    add_baud_argument(p)
    p.add_argument("--calibration", metavar="DIR",
                   help="bench: folder with camera.yaml, floor.yaml, markers.yaml (as for host run; default .)")
    p.add_argument("--yes", action="store_true", help="bench: start the step tests without asking")
    p.add_argument("--scenario", help="scenario for the robot profile and sim (default bench)")
    p.add_argument("--feedback", choices=("vision", "state"), default="vision", help="sim: poses from the camera or the plant")
    p.add_argument("--duties", help="comma-separated duties to step through (default 0.45..1.0)")
    p.add_argument("-o", "--output", help="motor file to write (default motor.yaml; with --bench: in its calibration folder)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print the summary as the last stdout line")
    from host.cli.bench_options import add_bench_option

    add_bench_option(p)


def run(args: argparse.Namespace) -> int:
    from calibration.motor import StepTestConfig, fit_motor, run_step_tests, write_motor_file
    from host.cli import CliError
    from host.control import load_gains
    from host.model import load_profile
    from host.scenario import load_scenario

    if not args.sim and not (args.camera and args.port):
        raise CliError("give --camera and --port (the bench), or --sim")
    scenario = load_scenario(args.scenario or "bench")
    profile = load_profile(scenario.robot)
    if profile.actuator.kind != "dc_motor":
        raise CliError(f"robot '{profile.name}' has no DC motors to calibrate (actuator kind '{profile.actuator.kind}')")
    config = StepTestConfig()
    if args.duties:
        try:
            config = StepTestConfig(duties=tuple(float(d) for d in args.duties.split(",")))
        except ValueError:
            raise CliError(f"--duties '{args.duties}': give numbers like 0.4,0.6,0.8") from None
    gains = load_gains(scenario.gains)
    if args.sim:
        poses, link, clock, ends = _sim_pose_source(args, scenario, profile, gains)
    else:
        poses, link, clock, ends = _bench_pose_source(args, scenario, profile, gains)
    try:
        records = run_step_tests(clock, link, poses, config)
        telemetry = link.latest_telemetry()
    finally:
        ends.close()
    g, m = profile.geometry, profile.actuator.motor
    # the battery as the firmware measured it during the steps (the profile's nominal otherwise)
    supply_v = telemetry.battery_v if telemetry is not None and telemetry.battery_v > 3.0 else m.supply_v
    fit = fit_motor(records, g.mass_kg, g.wheel_radius_m, supply_v)
    write_motor_file(args.output, fit, profile.name)
    summary = {"output": args.output, "back_emf_v_s_per_rad": fit.back_emf_v_s_per_rad,
               "dead_band_v": fit.dead_band_v, "resistance_over_efficiency_ohm": fit.resistance_over_efficiency_ohm,
               "time_constant_s": fit.time_constant_s, "response_delay_s": fit.response_delay_s,
               "speed_line_r2": fit.speed_line_r2,
               "position_rms_m": fit.position_rms_m, "steps_used": fit.steps_used}
    if args.sim:
        summary["plant"] = _plant_effective(profile)
    from host.cli import print_summary

    print_summary(summary, args.json)
    return 0


def _plant_effective(profile) -> dict:
    """The sim plant's effective values (viscous and Coulomb friction fold into them, calibration/motor.py)."""
    m, f = profile.actuator.motor, profile.friction
    r_eta = m.resistance_ohm / m.gear_efficiency
    k_eff = m.back_emf_v_s_per_rad + f.viscous_nm_s_per_rad * r_eta / m.back_emf_v_s_per_rad
    return {"back_emf_v_s_per_rad": k_eff, "dead_band_v": m.driver_drop_v + r_eta * f.coulomb_nm / m.back_emf_v_s_per_rad,
            "resistance_over_efficiency_ohm": k_eff * r_eta / m.back_emf_v_s_per_rad}


def _sim_pose_source(args, scenario, profile, gains):
    from host.cli.compose import compose_sim

    ends = compose_sim(scenario, profile, gains, scenario.control_period_s, args.feedback, args.seed)
    world, clock = ends.world, ends.clock
    if ends.feed is not None:
        feed = ends.feed

        def poses():
            return [(m.capture_time_s, m.pose) for m in feed.poll() if m.pose is not None]
    else:
        last = [clock.now_s()]

        def poses():
            out, t = [], last[0]
            while t + scenario.control_period_s <= clock.now_s():
                t += scenario.control_period_s
                out.append((t, world.plant.pose_at(t)))
            last[0] = t
            return out

    return poses, ends.link, clock, ends


def _bench_pose_source(args, scenario, profile, gains):
    """The real robot: camera → tracker → floor poses; the firmware on --port (armed after asking)."""
    from host.cli.compose import compose_bench
    from host.cli.run import _confirm_with

    ends = compose_bench(args.camera, args.port, args.calibration or ".", scenario, profile, gains, profile.actuator,
                         _confirm_with(args), baud=args.baud)
    feed = ends.feed

    def poses():
        return [(m.capture_time_s, m.pose) for m in feed.poll() if m.pose is not None]

    return poses, ends.link, ends.clock, ends
