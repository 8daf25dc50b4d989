"""`rfemb simulate SCENARIO`: one simulation, its residual vibration, optional result file (DESIGN §4)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis import Scenario, VibrationReport, vibration_report
from rfemb.analysis._metrics import warm_up as warm_up_report
from rfemb.integrate import warm_up
from rfemb.integrate._methods import METHODS
from rfemb.io import load_scenario, save_result
from rfemb.io._results import FORMATS, result_format

from ._common import InputError, add_model_arguments, check_output, finite, model_overrides


def register(sub) -> None:
    """Add the `simulate` subcommand to the subparsers `sub`."""
    sim = sub.add_parser("simulate", help="simulate a scenario and report its residual vibration")
    add_model_arguments(sim)
    sim.add_argument(
        "--t-end",
        type=finite("--t-end"),
        metavar="T",
        help="end of the simulation, s (default: the model's, t_stop + 1.5 in the shipped ones)",
    )
    sim.add_argument(
        "--method",
        help=f"integrator: {', '.join(METHODS)} (default: the model's [simulation] method, "
        "modal in the shipped ones: exponential, stiff part exact)",
    )
    sim.add_argument(
        "--rtol", type=finite("--rtol"), help="relative tolerance of SciPy methods (default: the model's, 1e-6)"
    )
    sim.add_argument(
        "--atol", type=finite("--atol"), help="absolute tolerance of SciPy methods (default: the model's, 1e-8)"
    )
    sim.add_argument(
        "--max-wall",
        type=finite("--max-wall"),
        metavar="S",
        help="wall-time budget of the integration, s: past it the run stops with an error naming t and the state "
        "(default: the model's [simulation] max_wall, else 3600)",
    )
    sim.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    sim.add_argument(
        "--out",
        type=Path,
        metavar="FILE",
        help=f"write the time series and metadata; format by suffix: {', '.join(FORMATS)} "
        "(CSV columns t, q1..qn, tip_x, tip_y, tip_z, then rates, torques, other frames; "
        "read back with rfemb.load_result)",
    )
    sim.set_defaults(run=run)


def _scenario(args) -> Scenario:
    """The scenario of the command line: the model with its overrides, solver options included."""
    if args.method is not None and args.method not in METHODS:
        raise InputError(f"--method must be one of {', '.join(METHODS)}, got {args.method!r}")
    for flag, value in (("--rtol", args.rtol), ("--atol", args.atol), ("--max-wall", args.max_wall)):
        if value is not None and value <= 0:
            raise InputError(f"{flag} must be > 0, got {value}")
    check_output("--out", args.out)
    settings = {"t_end": args.t_end, "method": args.method, "rtol": args.rtol, "atol": args.atol}
    settings["max_wall"] = args.max_wall
    overrides = model_overrides(args) | {f"simulation.{k}": v for k, v in settings.items() if v is not None}
    return load_scenario(args.scenario, overrides)


def _first_mode(scenario: Scenario) -> tuple[float, float]:
    """(period s, decay rate ζω 1/s) of the lowest beam mode at the final (stopped) pose."""
    modes = scenario.modes()
    return float(modes.periods_s[0]), float(modes.damping_ratios[0] * 2 * np.pi * modes.frequencies_hz[0])


def _report_keys(report: VibrationReport, driven, modal_decay: float) -> dict:
    """The extra `--json` keys of the vibration report (mm, mrad, N·m, s)."""
    xyz = ("x", "y", "z")
    return {
        "tip_equilibrium_m": report.tip_equilibrium.tolist(),
        "residual_tip_ptp_mm": dict(zip(xyz, (report.tip_ptp * 1e3).tolist())),
        "residual_tip_rms_mm": dict(zip(xyz, (report.tip_rms * 1e3).tolist())),
        "residual_tip_displacement_ptp_mm": report.displacement_ptp * 1e3,
        "residual_tip_displacement_rms_mm": report.displacement_rms * 1e3,
        "residual_tip_displacement_max_mm": report.displacement_max * 1e3,
        "residual_joint_rms_mrad": {str(j + 1): v * 1e3 for j, v in report.joint_rms.items()},
        "decay_rate_per_s": report.decay_rate,
        "decay_amplitude_mm": report.decay_amplitude * 1e3,
        "decay_peaks": report.decay_peaks,
        "modal_decay_rate_per_s": modal_decay,
        "peak_driving_torque_Nm": {str(j + 1): float(v) for j, v in zip(driven, report.peak_torques)},
        "peak_driving_torque_time_s": {str(j + 1): float(v) for j, v in zip(driven, report.peak_torque_times)},
        "peak_bending_moment_Nm": report.peak_bending_moment,
        "peak_bending_moment_time_s": report.peak_bending_time,
    }


def _check_out_format(path: Path | None) -> None:
    """InputError unless `path` is None or a writable result-file name (suffix known, h5py present for HDF5)."""
    check_output("--out", path)
    if path is not None:
        try:
            result_format(path)
        except ModelError as err:
            raise InputError(f"--out: {err}") from None


def _check_long_enough(scenario: Scenario, period: float) -> None:
    """InputError unless the residual window holds at least one first-mode period."""
    need = scenario.t_stop + 0.05 + period
    if scenario.t_end < need:
        raise InputError(
            f"t_end (--t-end or the model's simulation.t_end) must be ≥ t_stop + 0.05 s + one first-mode "
            f"period ({period:.4g} s) = {need:.4g} s, got {scenario.t_end:.6g}"
        )


def _summary(scenario: Scenario, result, modal_decay: float) -> dict:
    """The --json object (DESIGN §4) without its wall time: residuals, the vibration report, peak
    gripper loads and the integrator's counts."""
    residual = scenario.residual(result)
    joints, gripper = scenario.residual_joints, scenario.gripper_joint
    report = vibration_report(result, scenario.window, frame=scenario.tip_frame, joints=joints, gripper=gripper)
    return {
        "scenario": scenario.name,
        "model_source": scenario.source,
        "model_sha256": scenario.source_sha256,
        "braking_time": scenario.braking_time,
        "damping": scenario.damping,
        "t_brake_start": scenario.t_brake,
        "t_stop": scenario.t_stop,
        "t_end": scenario.t_end,
        "residual_tip_range_mm": residual.tip_range * 1e3,
        "residual_joint_range_mrad": {str(j + 1): v * 1e3 for j, v in residual.joint_range.items()},
        "residual_window_s": list(residual.window),
        "tip_final_m": residual.tip_final.tolist(),
        **_report_keys(report, result.driven, modal_decay),
        "peak_gripper_force_N": report.peak_gripper_force,
        "peak_gripper_torque_Nm": report.peak_gripper_torque,
        "n_coordinates": scenario.model.n,
        "driven_joints": [int(j) + 1 for j in result.driven],
        "method": result.method,
        "fallback": result.fallback,
        "rtol": result.rtol,
        "atol": result.atol,
        "max_step_s": result.max_step,
        "n_steps": result.n_steps,
        "nfev": result.nfev,
        "status": result.status.name.lower(),
    }


def _print_summary(scenario: Scenario, summary: dict) -> None:
    """Three human-readable lines: the case, the residual ranges, the integrator's work."""
    joints = ", ".join(f"joint {k}: {v:.4g} mrad" for k, v in summary["residual_joint_range_mrad"].items())
    braking = "no braking drives" if scenario.braking_time is None else f"Δt_b = {scenario.braking_time:g} s"
    window = summary["residual_window_s"]
    print(
        f"{scenario.name}: {braking}, c = {scenario.damping:g} N·m·s/rad, "
        f"braking {scenario.t_brake:.6g}–{scenario.t_stop:.6g} s, simulated to {scenario.t_end:.6g} s"
    )
    print(
        f"residual tip range {summary['residual_tip_range_mm']:.4g} mm; {joints} "
        f"(window {window[0]:.4g}–{window[1]:.4g} s)"
    )
    print(f"{summary['n_steps']} steps, {summary['nfev']} evaluations, {summary['wall_time_s']:.2f} s")


def run(args) -> int:
    """Run `rfemb simulate`; returns the exit status."""
    _check_out_format(args.out)
    start = time.perf_counter()
    scenario = _scenario(args)  # bad input fails before the compiled kernels load
    built = time.perf_counter() - start
    warm_up()  # Numba's one-time loading is not part of wall_time_s (DESIGN §4)
    warm_up_report()
    start = time.perf_counter()
    period, modal_decay = _first_mode(scenario)
    _check_long_enough(scenario, period)
    result = scenario.simulate()
    summary = _summary(scenario, result, modal_decay)
    summary["wall_time_s"] = built + time.perf_counter() - start
    if args.out is not None:
        save_result(args.out, result, scenario, metadata={"summary": summary})
    if args.json:
        print(json.dumps(summary))
    else:
        _print_summary(scenario, summary)
    return 0
