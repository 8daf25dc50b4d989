"""`rfemb plan MODEL`: the braked joints' stop that leaves the least residual vibration.

:func:`rfemb.analysis.plan_stop` in `--duration T` (default the model's braking length) or, with
`--min-time`, :func:`rfemb.analysis.min_time_stop`: the shortest plan whose simulated residual tip
range is ≤ `--target MM` (default 5 % of the model's own braking's). `--robust PCT` minimises the
worst case over the SDE stiffness band ±PCT % (and `--damping-range A B`). `--limits FILE` reads a
TOML file of `velocity`, `acceleration`, `jerk` and `torque` bounds, each one number for every
planned joint or a table {joint name = bound}, and `position` bounds, [lower, upper] or a table of
them. `--out PLAN.toml` writes the model file with the braked joints' drives replaced by the plan's
polynomial ones (`rfemb simulate PLAN.toml` verifies it); `--out PLAN.csv` the controller's table t,
q, q', q'' of each planned joint at `--rate` Hz. `--to JOINT=VALUE ...` plans a rest-to-rest motion
of held joints instead, `--to-frame FRAME --move DX DY DZ [--orientation-at Q...]` one that moves a
frame in Cartesian space (inverse kinematics: :func:`rfemb.analysis.frame_target`), from the model's
pose or `--from JOINT=VALUE ...`; with velocity, acceleration and jerk limits it is compared with
the time-optimal motion within them."""

from __future__ import annotations

import csv
import json
import math
import tomllib
from pathlib import Path

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis import (
    FrameTarget,
    Limits,
    Scenario,
    StopPlan,
    along_bending,
    controller_samples,
    frame_target,
    held_at,
    min_jerk_drives,
    min_time_stop,
    motion_scenario,
    plan_stop,
    planned_joints,
    task_joints,
    time_optimal_drives,
)
from rfemb.analysis._plan import FINAL, VERIFY
from rfemb.analysis._plan_linear import OBJECTIVES
from rfemb.io import atomic_write, write_robot_log
from rfemb.io._modelfile import resolve_source
from rfemb.io._tomlout import toml_text
from rfemb.model import Locked

from ._common import InputError, add_model_arguments, check_output, finite, positive_int, require_braking, scenario_of

LIMIT_KEYS = ("velocity", "acceleration", "jerk", "torque", "position")


def register(sub) -> None:
    """Add the `plan` subcommand to the subparsers `sub`."""
    p = sub.add_parser("plan", help="the stop (a designed motion of the braked joints) leaving the least vibration")
    add_model_arguments(p, braking=False)
    task = p.add_mutually_exclusive_group()
    task.add_argument("--stop", action="store_true", help="plan the stop from the phase-A speeds to rest (default)")
    task.add_argument(
        "--to",
        nargs="+",
        metavar="JOINT=VALUE",
        help="plan the rest-to-rest motion of these held joints to these positions (rad or m), from t = 0",
    )
    task.add_argument(
        "--to-frame",
        metavar="FRAME",
        help="plan the rest-to-rest motion that moves this frame or body (e.g. clamp) by --move (inverse kinematics)",
    )
    p.add_argument(
        "--move",
        type=finite("--move"),
        nargs=3,
        metavar=("DX", "DY", "DZ"),
        help="with --to-frame: the frame's displacement in the base frame, m",
    )
    p.add_argument(
        "--orientation-at",
        type=finite("--orientation-at"),
        nargs="+",
        metavar="Q",
        help="with --to-frame: end with the frame's orientation at these positions of the moved joints "
        "(default: the orientation kept)",
    )
    p.add_argument(
        "--from",
        dest="start",
        nargs="+",
        metavar="JOINT=VALUE",
        help="start a motion with these held joints at these positions (rad or m) instead of the model's",
    )
    when = p.add_mutually_exclusive_group()
    when.add_argument("--duration", type=finite("--duration"), metavar="T", help="stop duration, s (default: Δt_b)")
    when.add_argument("--min-time", action="store_true", help="the shortest stop leaving ≤ --target")
    p.add_argument(
        "--target",
        type=finite("--target"),
        metavar="MM",
        help="with --min-time: residual tip range, mm (default 5 %% of the model's braking's)",
    )
    p.add_argument(
        "--robust", type=finite("--robust"), metavar="PCT", help="worst case over SDE stiffness ±PCT %% (0 < PCT < 50)"
    )
    p.add_argument(
        "--damping-range",
        type=finite("--damping-range"),
        nargs=2,
        metavar=("A", "B"),
        help="with --robust: SDE damping in [A, B] N·m·s/rad",
    )
    p.add_argument(
        "--limits",
        type=Path,
        metavar="FILE",
        help="TOML file of velocity, acceleration, jerk, torque and position bounds",
    )
    p.add_argument("--objective", choices=OBJECTIVES, default="tip", help="residual measure minimised (default tip)")
    p.add_argument("--final", choices=FINAL, default="fixed", help="final pose: the model's (fixed, default) or free")
    p.add_argument(
        "--intervals",
        type=positive_int("--intervals"),
        metavar="L",
        help="spline intervals (default 2 per first-mode period)",
    )
    p.add_argument(
        "--rate",
        type=finite("--rate"),
        default=1000.0,
        metavar="HZ",
        help="controller rate of --out .csv (default 1000)",
    )
    p.add_argument(
        "--out",
        type=Path,
        metavar="PLAN.toml|PLAN.csv|PLAN.log.csv",
        help="write the plan as a model file, a controller table or a robot log (rfemb replay reads it)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=run)


def read_limits(path: Path, scenario: Scenario, joints) -> Limits:
    """The :class:`rfemb.analysis.Limits` of a limits file, per planned joint (InputError on bad input)."""
    try:
        document = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"--limits: cannot read {str(path)!r}: {getattr(err, 'strerror', None) or err}") from None
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"--limits: {path}: not valid TOML ({err})") from None
    stray = sorted(set(document) - set(LIMIT_KEYS))
    if stray:
        raise InputError(f"--limits: {path}: unknown key {stray[0]!r}; expected {', '.join(LIMIT_KEYS)}")
    names = [scenario.model.names[j] for j in joints]
    values = {}
    known = set(scenario.model.names)  # a table may name joints this plan does not move (a robot's whole file)
    position = _position_limits(path, document.pop("position"), names, known) if "position" in document else None
    for key, given in document.items():
        if isinstance(given, dict):
            unknown = sorted(set(given) - known)
            if unknown:
                raise InputError(f"--limits: {path}: {key}: {unknown[0]!r} is not a joint of the model")
            given = [given.get(n, math.inf) for n in names]
        elif isinstance(given, list) and len(given) != len(names):
            raise InputError(f"--limits: {path}: {key}: expected {len(names)} values ({', '.join(names)})")
        values[key] = given
    for key, given in values.items():
        items = given if isinstance(given, list) else [given]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 for v in items):
            raise InputError(f"--limits: {path}: {key}: expected numbers > 0, got {given!r}")
        values[key] = [1e300 if v == math.inf else float(v) for v in items] if isinstance(given, list) else float(given)
    return Limits(**values, position=position)


def _position_limits(path: Path, given, names: list, known: set) -> list:
    """(k, 2) lower and upper bounds of a limits file's `position`: one [lower, upper] for every joint or a
    table {joint name = [lower, upper]} (a joint left out unbounded; `known`: the model's joint names)."""
    where = f"--limits: {path}: position"
    if isinstance(given, dict):
        unknown = sorted(set(given) - known)
        if unknown:
            raise InputError(f"{where}: {unknown[0]!r} is not a joint of the model")
        pairs = [given.get(n, [-1e300, 1e300]) for n in names]
    else:
        pairs = [given] * len(names)
    for pair in pairs:
        numbers = isinstance(pair, list) and len(pair) == 2
        if not numbers or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in pair):
            raise InputError(f"{where}: expected [lower, upper] (rad or m) or a table of them, got {pair!r}")
        if not (math.isfinite(pair[0]) and math.isfinite(pair[1]) and pair[0] < pair[1]):
            raise InputError(f"{where}: expected finite lower < upper, got {pair!r}")
    return [[float(lo), float(hi)] for lo, hi in pairs]


def _assignments(flag: str, items, scenario: Scenario) -> dict:
    """{joint index: position} of JOINT=VALUE items (InputError on bad input)."""
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or name not in scenario.model.names:
            raise InputError(f"{flag}: expected JOINT=VALUE with a joint of the model, got {item!r}")
        try:
            value = float(text)
        except ValueError:
            raise InputError(f"{flag}: {name}: expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise InputError(f"{flag}: {name}: expected a finite number, got {text!r}")
        out[scenario.model.names.index(name)] = value
    return out


def _start(args, scenario: Scenario) -> Scenario:
    """The scenario with --from's start pose (InputError on bad input)."""
    if args.start is None:
        return scenario
    pose = _assignments("--from", args.start, scenario)
    for j in pose:
        if not isinstance(scenario.drives.get(j), Locked):
            raise InputError(f"--from: {scenario.model.names[j]} is not held by a locked drive in the model")
    return held_at(scenario, pose)


def _frame_task(args, scenario: Scenario) -> tuple[FrameTarget, Limits]:
    """The inverse kinematics of --to-frame/--move/--orientation-at and the limits of its joints."""
    try:
        joints = task_joints(scenario, args.to_frame)
    except ModelError as err:
        raise InputError(f"--to-frame: {err}") from None
    if not joints:
        raise InputError(f"--to-frame: no joint held by a locked drive moves {args.to_frame!r}")
    limits = read_limits(args.limits, scenario, joints) if args.limits is not None else Limits()
    if args.orientation_at is not None and len(args.orientation_at) != len(joints):
        names = ", ".join(scenario.model.names[j] for j in joints)
        raise InputError(
            f"--orientation-at: expected {len(joints)} positions ({names}), got {len(args.orientation_at)}"
        )
    try:
        task = frame_target(
            scenario, args.to_frame, args.move, orientation_at=args.orientation_at, bounds=limits.range(len(joints))
        )
    except ModelError as err:
        raise InputError(f"--to-frame: {err}") from None
    return task, limits


def _check(args) -> None:
    for flag, given in (("--to", args.to), ("--to-frame", args.to_frame)):
        if given is not None and args.duration is None and not args.min_time:
            raise InputError(f"{flag} needs --duration T or --min-time")
    if args.to_frame is not None and args.move is None:
        raise InputError("--to-frame needs --move DX DY DZ")
    for flag, given in (("--move", args.move), ("--orientation-at", args.orientation_at)):
        if given is not None and args.to_frame is None:
            raise InputError(f"{flag} needs --to-frame FRAME")
    if args.start is not None and args.to is None and args.to_frame is None:
        raise InputError("--from needs --to or --to-frame")
    if args.target is not None and not args.min_time:
        raise InputError("--target needs --min-time")
    if args.target is not None and not args.target > 0:
        raise InputError(f"--target must be > 0 mm, got {args.target:g}")
    if args.robust is not None and not 0 < args.robust < 50:
        raise InputError(f"--robust must be a percentage in (0, 50), got {args.robust:g}")
    if args.damping_range is not None and args.robust is None:
        raise InputError("--damping-range needs --robust PCT")
    if not args.rate > 0:
        raise InputError(f"--rate must be > 0 Hz, got {args.rate:g}")
    if args.out is not None and args.out.suffix not in (".toml", ".csv"):
        raise InputError(f"--out: expected a .toml, .csv or .log.csv file, got {str(args.out)!r}")
    check_output("--out", args.out)


def run(args) -> int:
    _check(args)
    scenario = _start(args, scenario_of(args))
    task = None
    if args.to_frame is not None:
        task, limits = _frame_task(args, scenario)
        target = task.target
    else:
        target = None if args.to is None else _assignments("--to", args.to, scenario)
        if target is None:
            require_braking(scenario, "rfemb plan")
        joints = planned_joints(scenario, target)
        limits = read_limits(args.limits, scenario, joints) if args.limits is not None else Limits()
    if target is not None:
        scenario = along_bending(scenario, target)
    options = dict(
        limits=limits,
        objective=args.objective,
        final=args.final,
        stiffness_pct=args.robust,
        damping_range=args.damping_range,
        intervals=args.intervals,
        target=target,
    )
    period = float(scenario.modes().periods_s[0])
    if target is None:
        longest = compared = scenario.braking_time
        reference = _braking_residual(scenario, compared)
    else:
        longest = args.duration or 4.0
        compared = None if _bounded(limits) else longest
        shortest = _shortest(scenario, target, limits)
        if shortest is not None and args.duration is not None and args.duration < shortest:
            raise InputError(
                f"--duration {args.duration:g} s is shorter than the time-optimal motion within the limits "
                f"({shortest:.6g} s): no motion that short meets them"
            )
        reference = _motion_reference(scenario, target, limits, compared)
        if shortest is not None:  # --min-time searches from the time-optimal motion's duration to twice it
            period, longest = shortest, 2.0 * shortest
    if args.min_time:
        goal = 0.05 * reference if args.target is None else args.target * 1e-3
        plan = min_time_stop(scenario, goal, bounds=(period, longest), **options)
    else:
        plan = plan_stop(scenario, scenario.braking_time if args.duration is None else args.duration, **options)
    if args.out is not None:
        _write(args.out, plan, scenario, args.rate)
    if plan.duration == compared:  # the reference already is of the plan's duration
        same = reference
    elif target is None:
        same = _braking_residual(scenario, plan.duration)
    else:
        same = _motion_reference(scenario, target, limits, plan.duration)
    summary = _summary(plan, scenario, reference, same, args, limits)
    if task is not None:
        summary["cartesian"] = _task_summary(task, scenario)
    if args.json:
        print(json.dumps(summary))
    else:
        _print(summary)
    return 0


def _braking_residual(scenario: Scenario, duration: float) -> float:
    """m, the residual tip range of the model's constant braking lasting `duration`."""
    case = scenario.with_braking(duration)
    return case.residual(case.simulate(**VERIFY), joints=()).tip_range


def _bounded(limits: Limits) -> bool:
    """Whether `limits` bound the velocity, acceleration and jerk (the time-optimal motion exists)."""
    return all(getattr(limits, key) is not None for key in ("velocity", "acceleration", "jerk"))


def _shortest(scenario: Scenario, target: dict, limits: Limits) -> float | None:
    """s, the time-optimal motion's duration within the velocity, acceleration and jerk limits (None without
    all three)."""
    if not _bounded(limits):
        return None
    return float(max(d.breakpoints[-1] for d in time_optimal_drives(scenario, target, limits).values()))


def _motion_reference(scenario: Scenario, target: dict, limits: Limits, duration: float | None) -> float:
    """m, the residual tip range of the motion a plan is compared with: the time-optimal motion within the
    velocity, acceleration and jerk limits (at its minimum time, or slowed to `duration` s if that is longer),
    or without them the minimum-jerk (quintic) rest-to-rest motion of `duration` s."""
    if _bounded(limits):
        drives = time_optimal_drives(scenario, target, limits, duration=duration)
    else:
        drives = min_jerk_drives(scenario, target, duration)
    case = motion_scenario(scenario, drives)
    return case.residual(case.simulate(**VERIFY), joints=()).tip_range


def _summary(plan: StopPlan, scenario: Scenario, braking: float, same: float, args, limits: Limits) -> dict:
    names = [scenario.model.names[j] for j in plan.joints]
    return {
        "scenario": scenario.name,
        "model_source": scenario.source,
        "duration_s": plan.duration,
        "t_brake": plan.scenario.t_brake,
        "t_stop": plan.scenario.t_stop,
        "joints": names,
        "speeds": plan.speeds.tolist(),
        "intervals": plan.intervals,
        "tip_axis": "xyz"[scenario.vertical],
        "objective": plan.objective,
        "final": plan.final,
        "robust_pct": args.robust,
        "residual_tip_range_mm": plan.tip_range * 1e3,
        "worst_residual_tip_range_mm": plan.worst_tip_range * 1e3,
        "band": [{"stiffness_scale": s, "damping": c, "residual_tip_range_mm": r * 1e3} for s, c, r, _ in plan.band],
        "task": "stop" if args.to is None and args.to_frame is None else "motion",
        "braking_time": scenario.braking_time,
        "reference": "the model's braking"
        if args.to is None and args.to_frame is None
        else (
            "the time-optimal motion within the limits (its minimum time; of the plan's duration if longer)"
            if _bounded(limits)
            else "the minimum-jerk motion of --duration (or 4 s)"
        ),
        "reference_residual_tip_range_mm": braking * 1e3,
        "same_duration_reference_residual_tip_range_mm": same * 1e3,
        "peaks": {key: dict(zip(names, values.tolist())) for key, values in plan.peaks.items()},
        "history": list(plan.history),
        "n_simulations": plan.n_simulations,
        "wall_time_s": plan.wall_time_s,
        "out": None if args.out is None else str(args.out),
    }


def _task_summary(task: FrameTarget, scenario: Scenario) -> dict:
    """The JSON record of a Cartesian task's inverse kinematics."""
    names = [scenario.model.names[j] for j in task.target]
    return {
        "frame": task.frame,
        "move_m": task.displacement.tolist(),
        "position_m": task.solution.position.tolist(),
        "start": dict(zip(names, task.start.tolist())),
        "target": dict(zip(names, task.target.values())),
        "position_error_m": task.position_error,
        "orientation_error_rad": task.orientation_error,
    }


def _print(s: dict) -> None:
    if "cartesian" in s:
        c = s["cartesian"]
        print(
            f"task      {c['frame']} moved by ({', '.join(f'{v:g}' for v in c['move_m'])}) m: inverse kinematics "
            f"leaves {c['position_error_m']:.2g} m, {c['orientation_error_rad']:.2g} rad"
        )
    print(
        f"plan      {s['scenario']}: {s['task']} of {s['duration_s']:.6g} s from t = {s['t_brake']:.6g} s "
        f"({', '.join(s['joints'])}; {s['intervals']} spline intervals, objective {s['objective']}, pose {s['final']})"
    )
    print(
        f"residual  {s['residual_tip_range_mm']:.4g} mm simulated; "
        f"{'the constant braking' if s['task'] == 'stop' else s['reference'].split(' (')[0]} of the same length "
        f"leaves {s['same_duration_reference_residual_tip_range_mm']:.4g} mm"
    )
    if len(s["band"]) > 1:
        print(f"band      worst {s['worst_residual_tip_range_mm']:.4g} mm over {len(s['band'])} models")
    for key, values in s["peaks"].items():
        print(f"peak {key:<12} " + ", ".join(f"{n} {v:.4g}" for n, v in values.items()))
    print(
        f"planned   {s['n_simulations']} simulations in {s['wall_time_s']:.2f} s"
        + (f"; wrote {s['out']}" if s["out"] else "")
    )


def _write(path: Path, plan: StopPlan, scenario: Scenario, rate: float) -> None:
    if path.name.endswith(".log.csv"):
        write_robot_log(path, plan.scenario, rate)
        return
    if path.suffix == ".csv":
        rows = controller_samples(plan, rate)
        names = [scenario.model.names[j] for j in plan.joints]
        with atomic_write(path) as fh:
            out = csv.writer(fh)
            out.writerow(["t"] + [f"{p}_{n}" for p in ("q", "qd", "qdd") for n in names])
            for i, t in enumerate(rows["t"]):
                out.writerow([repr(float(t))] + [repr(float(v)) for key in ("q", "qd", "qdd") for v in rows[key][i]])
        return
    with atomic_write(path) as fh:
        fh.write(toml_text(plan_document(plan, scenario)))


def plan_document(plan: StopPlan, scenario: Scenario) -> dict:
    """The scenario's model-file document with its braking drives replaced by the plan's polynomial ones."""
    document = json.loads(json.dumps(scenario.parameters["model"]))  # a deep copy
    document.pop("braking", None)
    names = {scenario.model.names[j]: j for j in plan.joints}
    for drive in document.get("drives", []):
        if drive.get("joint") in names:
            pieces = plan.scenario.drives[names[drive["joint"]]].pieces
            joint = drive["joint"]
            drive.clear()
            drive.update(
                joint=joint, type="polynomial", breaks=pieces[:, 0].tolist(), coefficients=pieces[:-1, 1:].tolist()
            )
    _fix_ratio_damping(document, scenario)
    simulation = document.setdefault("simulation", {})
    simulation.pop("t_end", None)
    simulation["settle"] = plan.scenario.t_end - plan.scenario.t_stop
    if simulation.get("method", "modal") == "modal":  # the residual is verified at this tolerance
        simulation["step_tol"] = VERIFY["step_tol"]
    robot = document.get("robot")
    if isinstance(robot, dict) and isinstance(robot.get("urdf"), str) and not robot["urdf"].startswith("rfemb:"):
        folder = resolve_source(scenario.source)[0].parent
        robot["urdf"] = str((folder / robot["urdf"]).resolve())
    document["description"] = (
        f"{document.get('description', '')} (stop planned by rfemb plan: {plan.duration:.6g} s)".strip()
    )
    return document


def _fix_ratio_damping(document: dict, scenario: Scenario) -> None:
    """Beams damped by a first-mode ratio get its solved loss time: the ratio is solved at the final
    pose, which the plan may move, so the written file keeps the damping the plan was made with."""
    beams = [
        b
        for b in document.get("beams", [])
        if isinstance(b.get("damping"), dict) and "first_mode_ratio" in b["damping"]
    ]
    if beams and scenario.beam is not None:
        j = int(np.ravel(scenario.beam.sde_joints)[0])
        tau = float(scenario.model.damping[j] / scenario.model.stiffness[j])
        for beam in beams:
            beam["damping"] = {"loss_time": tau}
