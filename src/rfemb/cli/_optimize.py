"""`rfemb optimize SCENARIO`: the braking length that minimises the residual vibration (DESIGN §4).

With `--robust PCT` (and `--damping-range A B`) it also gives the braking length whose worst
residual tip range over the SDE stiffness band ±PCT % (and damping band [A, B]) is least, and
how the nominal optimum degrades in that band (:func:`rfemb.analysis.robust_braking`), as the
JSON object `robust`; the other keys are unchanged. The explanation of the optimum's offset
from n·T₁ is :func:`rfemb.paper.explain`.
"""

from __future__ import annotations

import json

from rfemb.analysis import BrakingOptimum, RobustResult, Scenario, optimize_braking, robust_braking
from rfemb.analysis._metrics import warm_up as warm_up_report
from rfemb.integrate import warm_up
from rfemb.model import Braking
from rfemb.paper import explain

from ._common import InputError, add_model_arguments, finite, require_braking, scenario_of


def register(sub) -> None:
    """Add the `optimize` subcommand to the subparsers `sub`."""
    p = sub.add_parser("optimize", help="the braking length that leaves the least residual vibration")
    add_model_arguments(p, braking=False)
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--near",
        type=finite("--near"),
        metavar="S",
        help="the braking length asked about (baseline; default: the model's [braking] time)",
    )
    where.add_argument(
        "--range", type=finite("--range"), nargs=2, metavar=("A", "B"), help="search only braking lengths in [A, B] s"
    )
    p.add_argument(
        "--objective",
        default="tip",
        metavar="tip|joint:N",
        help="tip: residual tip range (default); joint:N: residual range of SDE joint N",
    )
    p.add_argument(
        "--max-decel",
        type=finite("--max-decel"),
        metavar="A",
        help="largest deceleration of any driven joint, rad/s² (Δt_b ≥ max|w_i|/A)",
    )
    p.add_argument(
        "--max-torque",
        type=finite("--max-torque"),
        metavar="T",
        help="largest peak driving torque of any driven joint, N·m (checked by simulation)",
    )
    p.add_argument(
        "--robust",
        type=finite("--robust"),
        metavar="PCT",
        help="also the length minimising the worst residual when every SDE stiffness is off by up to "
        "±PCT %% (0 < PCT < 50); searched in --range, else one period around the optimum",
    )
    p.add_argument(
        "--damping-range",
        type=finite("--damping-range"),
        nargs=2,
        metavar=("A", "B"),
        help="with --robust: the SDE damping is uncertain too, in [A, B] N·m·s/rad",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=run)


def _joint(text: str, scenario: Scenario) -> int | None:
    """0-based joint of `--objective joint:N` (None for tip), validated as a free SDE joint."""
    if text == "tip":
        return None
    free = scenario.system.free
    name, _, number = text.partition(":")
    if name != "joint" or not number.isdigit() or int(number) - 1 not in set(free.tolist()):
        raise InputError(
            f"--objective must be 'tip' or 'joint:N' with N a free SDE joint "
            f"({free[0] + 1}..{free[-1] + 1}), got {text!r}"
        )
    return int(number) - 1


def _check(args, longest: float) -> None:
    for flag, value in (("--max-decel", args.max_decel), ("--max-torque", args.max_torque)):
        if value is not None and value <= 0:
            raise InputError(f"{flag} must be > 0, got {value}")
    if args.near is not None and not 0 < args.near <= longest:
        raise InputError(f"--near must be in (0, {longest:g}] s (0 < Δt_b ≤ 2·T_eq), got {args.near}")
    if args.range is not None and not 0 < args.range[0] < args.range[1] <= longest:
        raise InputError(f"--range A B must satisfy 0 < A < B ≤ {longest:g} s, got {args.range[0]} {args.range[1]}")
    _check_robust(args)


def _check_robust(args) -> None:
    if args.robust is None:
        if args.damping_range is not None:
            raise InputError("--damping-range needs --robust PCT")
        return
    if not 0 < args.robust < 50:
        raise InputError(f"--robust must be a percentage in (0, 50), got {args.robust:g}")
    if args.damping_range is not None and not 0 <= args.damping_range[0] <= args.damping_range[1]:
        raise InputError(
            f"--damping-range A B must satisfy 0 ≤ A ≤ B, got {args.damping_range[0]:g} {args.damping_range[1]:g}"
        )
    for flag, value in (
        ("--objective", args.objective != "tip"),
        ("--max-decel", args.max_decel),
        ("--max-torque", args.max_torque),
    ):
        if value:
            raise InputError(f"--robust minimises the tip range without limits; it does not combine with {flag}")


def _robust_summary(r: RobustResult) -> dict:
    """The `robust` object of the JSON output (residuals in mm)."""
    return {
        "stiffness_pct": r.stiffness_pct,
        "damping_range": None if r.damping_range is None else list(r.damping_range),
        "stiffness_scales": r.stiffness_scales.tolist(),
        "dampings": r.dampings.tolist(),
        "bounds_s": list(r.bounds),
        "at_bound": r.at_bound,
        "braking_time": r.braking_time,
        "worst_residual_tip_range_mm": r.worst_residual * 1e3,
        "mean_residual_tip_range_mm": r.mean_residual * 1e3,
        "worst_case": {"stiffness_scale": r.worst_case[0], "damping": r.worst_case[1]},
        "nominal_braking_time": r.nominal_braking_time,
        "nominal_residual_tip_range_mm": r.nominal_residual * 1e3,
        "nominal_worst_residual_tip_range_mm": r.nominal_worst_residual * 1e3,
        "nominal_mean_residual_tip_range_mm": r.nominal_mean_residual * 1e3,
        "degradation_factor": r.degradation,
        "improvement_factor": r.improvement,
        "n_simulations": r.n_simulations,
        "wall_time_s": r.wall_time_s,
    }


def _print_robust(r: RobustResult) -> None:
    band = f"stiffness ±{r.stiffness_pct:g} %" + (
        "" if r.damping_range is None else f", c in [{r.damping_range[0]:g}, {r.damping_range[1]:g}] N·m·s/rad"
    )
    print(
        f"robust    {band} ({r.stiffness_scales.size} × {r.dampings.size} models, searched "
        f"[{r.bounds[0]:.4f}, {r.bounds[1]:.4f}] s): Δt_b = {r.braking_time:.6f} s, "
        f"worst {r.worst_residual * 1e3:.4g} mm "
        f"(s = {r.worst_case[0]:.4g}, c = {r.worst_case[1]:g}), mean {r.mean_residual * 1e3:.4g} mm"
    )
    print(
        f"nominal optimum in the band: worst {r.nominal_worst_residual * 1e3:.4g} mm, mean "
        f"{r.nominal_mean_residual * 1e3:.4g} mm ({r.degradation:.3g}× its nominal "
        f"{r.nominal_residual * 1e3:.4g} mm); "
        f"the robust length's worst case is {r.improvement:.3g}× lower"
    )
    if r.at_bound:
        print("the robust length is an end of the searched interval; a wider --range may do better")
    print(f"robust search: {r.n_simulations} simulations in {r.wall_time_s:.2f} s")


def _summary(opt: BrakingOptimum, scenario: Scenario, args) -> dict:
    """The JSON object of `rfemb optimize` (lengths s, residuals mm or mrad), the explanation included."""
    d = opt.diagnosis
    speeds = [abs(dr.speed) for dr in scenario.drives.values() if isinstance(dr, Braking)]
    unit = "mm" if opt.objective == "tip" else "mrad"
    return {
        "scenario": scenario.name,
        "damping": scenario.damping,
        "objective": opt.objective,
        "objective_unit": unit,
        "braking_time": opt.braking_time,
        "residual_tip_range_mm": opt.tip_range * 1e3,
        "objective_value": opt.value * 1e3,
        "estimate_s": opt.estimate,
        "mode_number": opt.mode_number,
        "period_s": opt.period,
        "estimate_residual_tip_range_mm": opt.estimate_tip_range * 1e3,
        "estimate_objective_value": opt.estimate_value * 1e3,
        "offset_from_estimate_ms": (opt.braking_time - opt.estimate) * 1e3,
        "baseline_braking_time": opt.baseline,
        "baseline_residual_tip_range_mm": opt.baseline_tip_range * 1e3,
        "baseline_objective_value": opt.baseline_value * 1e3,
        "reduction_factor": opt.reduction_factor,
        "bounds_s": list(opt.bounds),
        "at_bound": opt.at_bound,
        "max_decel": args.max_decel,
        "max_torque": args.max_torque,
        "peak_deceleration_rad_s2": max(speeds) / opt.braking_time,
        "peak_driving_torque_Nm": opt.peak_torque,
        "linear_optimum_s": d.linear_optimum,
        "linear_objective_value": d.linear_value * 1e3,
        "damping_ratio": d.damping_ratio,
        "decay_during_braking": d.decay_during_braking,
        "frequency_start_hz": d.frequency_start_hz,
        "frequency_stop_hz": d.frequency_stop_hz,
        "speed_deflection_mm": d.speed_deflection * 1e3,
        "decel_deflection_mm": d.decel_deflection * 1e3,
        "explanation": explain(opt, scenario.name),
        "n_simulations": opt.n_simulations,
        "wall_time_s": opt.wall_time_s,
    }


def run(args) -> int:
    """Run `rfemb optimize`; returns the exit status."""
    scenario = scenario_of(args)
    require_braking(scenario, "rfemb optimize")
    _check(args, 2.0 * scenario.equivalent_time)
    joint = _joint(args.objective, scenario)
    warm_up()  # Numba's one-time loading is not part of wall_time_s (DESIGN §4)
    if args.max_torque is not None:  # the peak torques' samples
        warm_up_report()
    opt = optimize_braking(
        scenario,
        near=args.near,
        bounds=None if args.range is None else tuple(args.range),
        joint=joint,
        max_decel=args.max_decel,
        max_torque=args.max_torque,
    )
    summary = _summary(opt, scenario, args)
    robust = None
    if args.robust is not None:
        robust = robust_braking(
            scenario,
            args.robust,
            damping_range=args.damping_range,
            nominal=opt,
            bounds=None if args.range is None else tuple(args.range),
        )
        summary["robust"] = _robust_summary(robust)
        summary["wall_time_s"] += robust.wall_time_s  # the whole command's work: nominal optimum and robust search
    if args.json:
        print(json.dumps(summary))
        return 0
    unit = summary["objective_unit"]
    print(f"{scenario.name}, c = {scenario.damping:g} N·m·s/rad, objective {opt.objective}")
    print(f"optimum   Δt_b = {opt.braking_time:.6f} s: {summary['objective_value']:.4g} {unit}")
    print(
        f"estimate  {opt.mode_number}·T₁ = {opt.estimate:.6f} s: {summary['estimate_objective_value']:.4g} {unit} "
        f"({summary['offset_from_estimate_ms']:+.3f} ms to the optimum)"
    )
    print(
        f"baseline  Δt_b = {opt.baseline:.6f} s: {summary['baseline_objective_value']:.4g} {unit}; "
        f"reduction factor {opt.reduction_factor:.3g}"
    )
    if opt.peak_torque is not None:
        print(f"peak driving torque at the optimum {opt.peak_torque:.4g} N·m (limit {args.max_torque:g})")
    print(summary["explanation"])
    print(f"{opt.n_simulations} simulations in {opt.wall_time_s:.2f} s")
    if robust is not None:
        _print_robust(robust)
    return 0
