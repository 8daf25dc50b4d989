"""`rfemb modes SCENARIO`: natural modes of the beam at a robot pose, optional state-space export (DESIGN §4)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from rfemb._version import __version__
from rfemb.analysis import (
    Cantilever,
    Modes,
    Scenario,
    euler_bernoulli_hz,
    natural_modes,
    state_space,
    uniform_cantilever,
)
from rfemb.dynamics import LinearModel, PartitionedSystem, fast_mass_matrix_and_bias, linearize
from rfemb.io import atomic_write

from ._common import add_model_arguments, check_output, scenario_of

EULER_BERNOULLI_MODES = 6
"""How many of the lowest modes get an Euler–Bernoulli value side by side."""


def register(sub) -> None:
    """Add the `modes` subcommand to the subparsers `sub`."""
    p = sub.add_parser("modes", help="natural frequencies and damping ratios of the beam at a robot pose")
    add_model_arguments(p, braking=False)
    p.add_argument(
        "--pose",
        choices=("initial", "final"),
        default="final",
        help="final: the stopped robot (default); initial: t = 0, moving at the phase-A speeds",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument(
        "--export", type=Path, metavar="F.npz", help="write M, C, K and the state space A, B, C_out, D (numpy .npz)"
    )
    p.set_defaults(run=run)


def _linear_model(scenario: Scenario, pose: str) -> tuple[PartitionedSystem, LinearModel]:
    system = scenario.system
    return system, linearize(system, 0.0 if pose == "initial" else scenario.t_stop)


def _load_kernel(scenario: Scenario) -> None:
    """Load (on the very first run, compile) the compiled kernels the linearisation evaluates: M and F, and the
    free force's complex-step Jacobians."""
    from rfemb.dynamics._tangent import force_jacobians

    zero = np.zeros(scenario.model.n)
    fast_mass_matrix_and_bias(scenario.model, zero, zero)
    system = scenario.system
    force_jacobians(system, 0.0, np.zeros(system.free.size), rates=False)


def _euler_bernoulli(beam: Cantilever | None, modes: Modes) -> dict:
    """JSON keys comparing the lowest modes with the continuous cantilever (null if not one)."""
    if beam is None:
        return {"euler_bernoulli_hz": None, "euler_bernoulli": None}
    count = min(EULER_BERNOULLI_MODES, modes.frequencies_hz.size)
    f_eb = euler_bernoulli_hz(beam, count)
    return {
        "euler_bernoulli_hz": f_eb.tolist(),
        "euler_bernoulli_relative_difference": (modes.frequencies_hz[:count] / f_eb - 1.0).tolist(),
        "euler_bernoulli": {
            "EI_Nm2": beam.EI,
            "mass_per_length_kg_m": beam.mass_per_length,
            "length_m": beam.length,
            "sections": beam.sections,
            "bending_planes": beam.planes,
            "source": "clamped-free Euler-Bernoulli beam, no gravity; EI = k*Delta (SDE stiffness times section "
            "length), rhoA = beam mass beyond the first SDE / (L - Delta/2), L = sections*Delta",
        },
    }


def _export(path: Path, scenario: Scenario, pose: str, linear: LinearModel, modes: Modes) -> None:
    """Atomically write the linearised model and its state space as a numpy .npz archive."""
    ss = state_space(linear, scenario.model, scenario.tip_frame)
    with atomic_write(path, "wb") as fh:
        np.savez(
            fh,
            M=linear.M,
            C=linear.C,
            K=linear.K,
            A=ss.A,
            B=ss.B,
            C_out=ss.C,
            D=ss.D,
            inputs=np.array(ss.inputs),
            outputs=np.array(ss.outputs),
            q_eq=linear.q,
            free_joints=linear.free + 1,
            driven_joints=linear.driven + 1,
            t=linear.t,
            pose=pose,
            scenario=scenario.name,
            damping=scenario.damping,
            frequencies_hz=modes.frequencies_hz,
            damping_ratios=modes.damping_ratios,
            shapes=modes.shapes,
            rfemb=__version__,
        )


def _finite_or_none(values) -> list:
    """`values` as a JSON list, null where a number is not finite (no ratio, an infinite period)."""
    return [float(v) if np.isfinite(v) else None for v in values]


def _cell(value: float, width: int, digits: int) -> str:
    """`value` in a table column, "-" when it is not finite."""
    return f"{value:{width}.{digits}f}" if np.isfinite(value) else f"{'-':>{width}}"


def run(args) -> int:
    """Run `rfemb modes`; returns the exit status."""
    start = time.perf_counter()
    check_output("--export", args.export)
    scenario = scenario_of(args)
    built = time.perf_counter() - start
    _load_kernel(scenario)  # Numba's one-time loading is not part of wall_time_s (DESIGN §4)
    start = time.perf_counter() - built
    system, linear = _linear_model(scenario, args.pose)
    modes = natural_modes(linear)
    beam = uniform_cantilever(scenario.model, system.free, scenario.tip_frame)
    if args.export is not None:
        _export(args.export, scenario, args.pose, linear, modes)
    summary = {
        "scenario": scenario.name,
        "pose": args.pose,
        "t_s": linear.t,
        "damping": scenario.damping,
        "robot": "moving at the phase-A speeds" if args.pose == "initial" else "at rest",
        "free_joints": (linear.free + 1).tolist(),
        "frequencies_hz": modes.frequencies_hz.tolist(),
        "damping_ratios": _finite_or_none(modes.damping_ratios),
        "periods_s": _finite_or_none(modes.periods_s),
        "mode_kinds": list(modes.kinds),
        **_euler_bernoulli(beam, modes),
        "export": None if args.export is None else str(args.export),
        "wall_time_s": time.perf_counter() - start,
    }
    if args.json:
        print(json.dumps(summary))
        return 0
    print(
        f"{scenario.name}, {args.pose} pose (t = {linear.t:g} s, robot {summary['robot']}), "
        f"c = {scenario.damping:g} N·m·s/rad: {modes.frequencies_hz.size} modes"
    )
    eb = summary["euler_bernoulli_hz"] or []
    print(" mode   f (Hz)     zeta       T (s)  kind" + ("           Euler-Bernoulli (Hz)" if eb else ""))
    for i, (f, z, T, kind) in enumerate(zip(modes.frequencies_hz, modes.damping_ratios, modes.periods_s, modes.kinds)):
        side = f"     {eb[i]:10.4f} ({f / eb[i] - 1:+.2%})" if i < len(eb) else ""
        print(f" {i + 1:4d} {f:10.4f} {_cell(z, 9, 5)} {_cell(T, 11, 6)}  {kind:<11}{side}")
    if beam is not None:
        print(
            f"Euler-Bernoulli: EI = {beam.EI:.6g} N·m² (k·Δ), ρA = {beam.mass_per_length:.6g} kg/m, "
            f"L = {beam.length:g} m"
        )
    return 0
