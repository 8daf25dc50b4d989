"""Command line: ``rfemb simulate planar|spatial ...`` (DESIGN §4).

Bad input prints one line on stderr and exits with status 2; a numerical failure prints
one line naming the time and exits with status 1.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from . import __version__
from .errors import ModelError, SimulationError
from .metrics import residual_vibration
from .modes import linearize, natural_modes
from .scenarios import SCENARIOS, Scenario
from .simulation import METHODS, PartitionedSystem, SimulationResult

__all__ = ["main"]

DEFAULTS = {"planar": {"braking": 0.509, "damping": 1.0}, "spatial": {"braking": 2.0, "damping": 10.0}}


class _InputError(Exception):
    """Bad command-line input; the message is printed as one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        raise _InputError(message)


def _finite(kind: str):
    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{kind} must be a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{kind} must be finite, got {text!r}")
        return value

    return convert


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="rfemb", description="Robots carrying elastic beams: simulate the paper's scenarios.")
    p.add_argument("--version", action="version", version=f"rfemb {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sim = sub.add_parser("simulate", help="simulate a scenario and report its residual vibration")
    sim.add_argument("scenario", help="planar or spatial")
    sim.add_argument("--braking", type=_finite("--braking"), metavar="S",
                     help="braking length Δt_b, s (default: planar 0.509, spatial 2.0)")
    sim.add_argument("--damping", type=_finite("--damping"), metavar="C",
                     help="SDE damping, N·m·s/rad (default: planar 1, spatial 10)")
    sim.add_argument("--t-end", type=_finite("--t-end"), metavar="T", help="end of the simulation, s (default t_stop + 1.5)")
    sim.add_argument("--method", default="modal",
                     help=f"integrator: {', '.join(METHODS)} (default modal: exponential, stiff part exact)")
    sim.add_argument("--rtol", type=_finite("--rtol"), default=1e-6, help="relative tolerance of SciPy methods (default 1e-6)")
    sim.add_argument("--atol", type=_finite("--atol"), default=1e-8, help="absolute tolerance of SciPy methods (default 1e-8)")
    sim.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    sim.add_argument("--out", type=Path, metavar="FILE.csv", help="write the time series (t, q1..qn, tip_x, tip_y, tip_z)")
    return p


def _scenario(args) -> Scenario:
    if args.scenario not in SCENARIOS:
        raise _InputError(f"unknown scenario {args.scenario!r}; expected one of: {', '.join(SCENARIOS)}")
    defaults = DEFAULTS[args.scenario]
    braking = defaults["braking"] if args.braking is None else args.braking
    damping = defaults["damping"] if args.damping is None else args.damping
    if args.method not in METHODS:
        raise _InputError(f"--method must be one of {', '.join(METHODS)}, got {args.method!r}")
    for flag, value in (("--rtol", args.rtol), ("--atol", args.atol)):
        if value <= 0:
            raise _InputError(f"{flag} must be > 0, got {value}")
    if args.out is not None and args.out.parent != Path("") and not args.out.parent.is_dir():
        raise _InputError(f"--out: directory {str(args.out.parent)!r} does not exist")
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


def _simulate(args) -> int:
    start = time.perf_counter()
    scenario = _scenario(args)
    if args.t_end is not None:
        period = _first_period(scenario)
        need = scenario.t_stop + 0.05 + period
        if args.t_end < need:
            raise _InputError(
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


def main(argv=None) -> int:
    """Entry point of the ``rfemb`` console script; returns the exit status."""
    try:
        args = _parser().parse_args(argv)
        return _simulate(args)
    except (_InputError, ModelError) as err:
        print(f"rfemb: error: {err}", file=sys.stderr)
        return 2
    except SimulationError as err:
        print(f"rfemb: simulation failed: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
