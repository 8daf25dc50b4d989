"""`rfemb simulate SCENARIO`: one simulation, its residual vibration, optional CSV (DESIGN §4)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from .. import __version__
from ..metrics import VibrationReport, residual_vibration, vibration_report
from ..modes import linearize, natural_modes
from ..partitioned import PartitionedSystem
from ..scenarios import SCENARIOS, Scenario
from ..simulation import METHODS, SimulationResult, warm_up
from ._common import InputError, atomic_write, check_output, finite, scenario_defaults

MAX_SETTLE = 100.0
"""s, longest simulated time after the stop accepted by --t-end (samples are kept in memory)."""


def register(sub) -> None:
    """Add the `simulate` subcommand to the subparsers `sub`."""
    sim = sub.add_parser("simulate", help="simulate a scenario and report its residual vibration")
    sim.add_argument("scenario", help="planar or spatial")
    sim.add_argument("--braking", type=finite("--braking"), metavar="S",
                     help="braking length Δt_b, s (default: planar 0.509, spatial 2.0)")
    sim.add_argument("--damping", type=finite("--damping"), metavar="C",
                     help="SDE damping, N·m·s/rad (default: planar 1, spatial 10)")
    sim.add_argument("--t-end", type=finite("--t-end"), metavar="T", help="end of the simulation, s (default t_stop + 1.5)")
    sim.add_argument("--method", default="modal",
                     help=f"integrator: {', '.join(METHODS)} (default modal: exponential, stiff part exact)")
    sim.add_argument("--rtol", type=finite("--rtol"), default=1e-6, help="relative tolerance of SciPy methods (default 1e-6)")
    sim.add_argument("--atol", type=finite("--atol"), default=1e-8, help="absolute tolerance of SciPy methods (default 1e-8)")
    sim.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    sim.add_argument("--out", type=Path, metavar="FILE.csv", help="write the time series (t, q1..qn, tip_x, tip_y, tip_z)")
    sim.set_defaults(run=run)


def _scenario(args) -> Scenario:
    braking, damping = scenario_defaults(args)
    if args.method not in METHODS:
        raise InputError(f"--method must be one of {', '.join(METHODS)}, got {args.method!r}")
    for flag, value in (("--rtol", args.rtol), ("--atol", args.atol)):
        if value <= 0:
            raise InputError(f"{flag} must be > 0, got {value}")
    check_output("--out", args.out)
    return SCENARIOS[args.scenario](braking, damping, t_end=args.t_end)


def _first_mode(scenario: Scenario) -> tuple[float, float]:
    """(period s, decay rate ζω 1/s) of the lowest beam mode at the final (stopped) pose."""
    system = PartitionedSystem(scenario.model, scenario.drives)
    modes = natural_modes(linearize(system, scenario.t_stop))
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


def _write_csv(path: Path, scenario: Scenario, result: SimulationResult, metadata: dict) -> None:
    """Atomically write the samples: '#' metadata lines, a header, one row per sample."""
    n = scenario.model.n
    header = ["t"] + [f"q{i + 1}" for i in range(n)] + ["tip_x", "tip_y", "tip_z"]
    table = np.column_stack([result.t, result.q, result.frames[scenario.tip_frame]])
    with atomic_write(path) as fh:
        for key, value in metadata.items():
            fh.write(f"# {key}: {json.dumps(value)}\n")
        np.savetxt(fh, table, delimiter=",", header=",".join(header), comments="", fmt="%.12g")


def run(args) -> int:
    """Run `rfemb simulate`; returns the exit status."""
    _scenario(args)  # bad input fails before the compiled kernels load
    warm_up()  # Numba's one-time loading is not part of wall_time_s (DESIGN §4)
    start = time.perf_counter()
    scenario = _scenario(args)
    period, modal_decay = _first_mode(scenario)
    if args.t_end is not None:
        if args.t_end > scenario.t_stop + MAX_SETTLE:
            raise InputError(f"--t-end must be ≤ t_stop + {MAX_SETTLE:g} s = {scenario.t_stop + MAX_SETTLE:.4g} s, "
                             f"got {args.t_end}")
        need = scenario.t_stop + 0.05 + period
        if args.t_end < need:
            raise InputError(
                f"--t-end must be ≥ t_stop + 0.05 s + one first-mode period ({period:.4g} s) = {need:.4g} s, got {args.t_end}"
            )
    result = scenario.simulate(method=args.method, rtol=args.rtol, atol=args.atol)
    residual = residual_vibration(result, scenario.window, frame=scenario.tip_frame, vertical=scenario.vertical,
                                  joints=scenario.residual_joints)
    report = vibration_report(result, scenario.window, frame=scenario.tip_frame, joints=scenario.residual_joints,
                              gripper=scenario.gripper_joint)
    grip_force, grip_torque = result.loads[scenario.gripper_joint]
    wall = time.perf_counter() - start
    summary = {
        "scenario": scenario.name,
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
        "peak_gripper_force_N": float(np.linalg.norm(grip_force, axis=1).max()),
        "peak_gripper_torque_Nm": float(np.linalg.norm(grip_torque, axis=1).max()),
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
        "wall_time_s": wall,
    }
    if args.out is not None:
        _write_csv(args.out, scenario, result, {"rfemb": __version__} | {
            k: summary[k] for k in ("scenario", "braking_time", "damping", "t_brake_start", "t_stop", "t_end",
                                    "method", "fallback", "rtol", "atol", "status")})
    if args.json:
        print(json.dumps(summary))
    else:
        joints = ", ".join(f"joint {k}: {v:.4g} mrad" for k, v in summary["residual_joint_range_mrad"].items())
        print(f"{scenario.name}: Δt_b = {scenario.braking_time:g} s, c = {scenario.damping:g} N·m·s/rad, "
              f"braking {scenario.t_brake:.6g}–{scenario.t_stop:.6g} s, simulated to {scenario.t_end:.6g} s")
        print(f"residual tip range {summary['residual_tip_range_mm']:.4g} mm; {joints} "
              f"(window {residual.window[0]:.4g}–{residual.window[1]:.4g} s)")
        print(f"{result.n_steps} steps, {result.nfev} evaluations, {wall:.2f} s")
    return 0
