"""`rfemb simulate SCENARIO`: one simulation, its residual vibration, optional CSV (DESIGN §4)."""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from .. import __version__
from ..metrics import residual_vibration
from ..modes import linearize, natural_modes
from ..partitioned import PartitionedSystem
from ..scenarios import SCENARIOS, Scenario
from ..simulation import METHODS, SimulationResult
from ._common import InputError, finite, scenario_defaults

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
    if args.out is not None and args.out.parent != Path("") and not args.out.parent.is_dir():
        raise InputError(f"--out: directory {str(args.out.parent)!r} does not exist")
    return SCENARIOS[args.scenario](braking, damping, t_end=args.t_end)


def _first_period(scenario: Scenario) -> float:
    """s, period of the lowest beam mode at the final (stopped) pose."""
    system = PartitionedSystem(scenario.model, scenario.drives)
    return float(natural_modes(linearize(system, scenario.t_stop)).periods_s[0])


def _write_csv(path: Path, scenario: Scenario, result: SimulationResult, metadata: dict) -> None:
    """Atomically write the samples: '#' metadata lines, a header, one row per sample."""
    n = scenario.model.n
    header = ["t"] + [f"q{i + 1}" for i in range(n)] + ["tip_x", "tip_y", "tip_z"]
    table = np.column_stack([result.t, result.q, result.frames[scenario.tip_frame]])
    fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".", prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            for key, value in metadata.items():
                fh.write(f"# {key}: {json.dumps(value)}\n")
            np.savetxt(fh, table, delimiter=",", header=",".join(header), comments="", fmt="%.12g")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def run(args) -> int:
    """Run `rfemb simulate`; returns the exit status."""
    start = time.perf_counter()
    scenario = _scenario(args)
    if args.t_end is not None:
        period = _first_period(scenario)
        need = scenario.t_stop + 0.05 + period
        if args.t_end < need:
            raise InputError(
                f"--t-end must be ≥ t_stop + 0.05 s + one first-mode period ({period:.4g} s) = {need:.4g} s, got {args.t_end}"
            )
    result = scenario.simulate(method=args.method, rtol=args.rtol, atol=args.atol)
    residual = residual_vibration(result, scenario.window, frame=scenario.tip_frame, vertical=scenario.vertical,
                                  joints=scenario.residual_joints)
    wall = time.perf_counter() - start
    grip_force, grip_torque = result.loads[scenario.gripper_joint]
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
        "peak_driving_torque_Nm": {str(j + 1): float(np.abs(result.driving_torques[:, k]).max())
                                   for k, j in enumerate(result.driven)},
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
              f"braking {scenario.t_brake:.4g}–{scenario.t_stop:.4g} s, simulated to {scenario.t_end:.4g} s")
        print(f"residual tip range {summary['residual_tip_range_mm']:.4g} mm; {joints} "
              f"(window {residual.window[0]:.4g}–{residual.window[1]:.4g} s)")
        print(f"{result.n_steps} steps, {result.nfev} evaluations, {wall:.2f} s")
    return 0
