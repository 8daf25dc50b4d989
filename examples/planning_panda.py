"""The Panda tasks of docs/planning.md: the ICRA 2023 study's three point-to-point tasks on the identified panda-strip.

Usage: python examples/planning_panda.py OUT_DIR [LOG_DIR]   (writes planning_panda.png and
planning_panda.json to OUT_DIR and prints the table; with LOG_DIR, each plan also as a robot log
that `rfemb replay panda-strip LOG` reads). The model is panda-strip with the beam identified on
all 24 logs of the public measurements (Mamedov et al., ICRA 2023, `beam_handling`;
docs/validation.md: stiffness scale 0.9859, ζ₁ 1.550 %), set by the model file's keys as
`rfemb plan panda-strip --set ...` does; the limits are examples/panda_limits.toml's. Every residual
is simulated at the planner's verification tolerance (rfemb.analysis._plan.VERIFY).
"""

import json
import math
import sys
import tempfile
import time
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from rfemb._errors import ModelError
from rfemb.analysis import (
    along_bending,
    frame_target,
    held_at,
    motion_scenario,
    perturbed_scenario,
    plan_stop,
    time_optimal_drives,
    zv_drives,
)
from rfemb.analysis._plan import VERIFY
from rfemb.analysis._plan_linear import final_pose, weights
from rfemb.cli._plan import read_limits
from rfemb.integrate import warm_up
from rfemb.io import load_scenario, read_robot_log, write_robot_log
from rfemb.validation import replay

PI = math.pi
IDENTIFIED = {  # docs/validation.md, fitted on all 24 logs (docs/validation/_fitted/all.toml)
    "beams[0].stiffness_scale": 0.9859008650054177,
    "beams[0].damping": {"first_mode_ratio": 0.015498836556360005},
}
TASKS = {  # q5 of the start, Δp of the clamp (m), the configuration of its end orientation, the study's shortest T
    "T1": (-PI / 2, (-0.2, 0.0, 0.0), None, 0.44),
    "T2": (0.0, (0.2, 0.0, -0.2), None, 0.46),
    "T3": (PI / 2, (0.2, 0.0, -0.2), [-PI / 2, -PI / 6, 0.0, -2 * PI / 3, 0.0, PI / 2, 3 * PI / 4], 0.81),
}
SCALES = (0.9, 0.925, 0.95, 0.975, 1.0, 1.025, 1.05, 1.075, 1.1)  # stiffness × for the figure and the worst case
RATE = 1000.0


def residual(case):
    """(m, J): the simulated residual tip range and the beam's modal energy at the end of the motion
    (its deviation from the final pose's equilibrium)."""
    result = case.simulate(**VERIFY)
    pose = final_pose(case)
    z = result.free_state([case.t_stop])[0] - pose.z_eq
    return case.residual(result, joints=()).tip_range, float(z @ weights(pose, "energy") @ z)


def peaks(case, joints, limits):
    """The largest |q'|/v, |q''|/a, |q'''|/j over the joints at 1 kHz (q''' by differences)."""
    t = np.arange(0.0, case.t_stop + 0.5 / RATE, 1.0 / RATE)
    ratios = {"velocity": 0.0, "acceleration": 0.0, "jerk": 0.0}
    for i, j in enumerate(joints):
        _, qd, qdd = case.drives[j](t)
        ratios["velocity"] = max(ratios["velocity"], np.abs(qd).max() / limits.velocity[i])
        ratios["acceleration"] = max(ratios["acceleration"], np.abs(qdd).max() / limits.acceleration[i])
        ratios["jerk"] = max(ratios["jerk"], (np.abs(np.diff(qdd)) * RATE).max() / limits.jerk[i])
    return ratios


def evaluate(name, case, joints, limits, wall=None):
    values = [residual(perturbed_scenario(case, s) if s != 1.0 else case) for s in SCALES]
    ranges, energies = (np.array(v) for v in zip(*values))
    return dict(
        motion=name,
        duration_s=case.t_stop,
        nominal_mm=ranges[SCALES.index(1.0)] * 1e3,
        worst_mm=ranges.max() * 1e3,
        curve_mm=(ranges * 1e3).tolist(),
        energy_J=energies[SCALES.index(1.0)],
        worst_energy_J=energies.max(),
        peaks=peaks(case, joints, limits),
        wall_time_s=wall,
    )


def torque_metric(case, path):
    """N·m: the predicted residual of `rfemb replay` (the validation's torque metric, band-passed external
    joint torques after the stop) of the motion written as a robot log to `path`."""
    write_robot_log(path, case, RATE)
    predicted = replay(case, read_robot_log(path)).residuals()[1]
    return predicted.residual


def plan_row(name, plan, joints, limits):
    row = evaluate(name, plan.scenario, joints, limits, plan.wall_time_s)
    row["n_simulations"] = plan.n_simulations
    row["intervals"] = plan.intervals
    return row


def min_time(start, target, limits, lo, hi, goal):
    """The shortest plan (2 ms) whose simulated nominal residual is ≤ goal, bisecting [lo, hi]."""
    best, spent = plan_stop(start, hi, target=target, limits=limits), 0.0
    spent += best.wall_time_s
    while hi - lo > 2e-3:
        mid = 0.5 * (lo + hi)
        try:
            plan = plan_stop(start, mid, target=target, limits=limits)
            spent += plan.wall_time_s
        except ModelError:  # no plan of this duration meets the limits
            lo = mid
            continue
        if plan.tip_range <= goal:
            hi, best = mid, plan
        else:
            lo = mid
    return best, spent


def main(out, logs=None):
    warm_up()
    model = load_scenario("panda-strip", IDENTIFIED)
    result = {}
    for task, (q5, move, orientation, duration) in TASKS.items():
        start = held_at(model, dict(enumerate([-PI / 2, -PI / 6, 0.0, -2 * PI / 3, q5, PI / 2, PI / 4])))
        clock = time.perf_counter()
        goal = frame_target(start, "clamp", move, orientation_at=orientation, bounds=LIMITS.range(7))
        ik_time = time.perf_counter() - clock
        start = along_bending(start, goal.target)
        joints = sorted(goal.target)
        rows = []
        fastest = motion_scenario(start, time_optimal_drives(start, goal.target, LIMITS))
        rows.append(evaluate("time-optimal", fastest, joints, LIMITS))
        slowed = motion_scenario(start, time_optimal_drives(start, goal.target, LIMITS, duration=duration))
        rows.append(evaluate("time-optimal, slowed to T", slowed, joints, LIMITS))
        shaped = motion_scenario(start, zv_drives(start, goal.target, LIMITS))
        rows.append(evaluate("ZV-shaped", shaped, joints, LIMITS))
        plan = plan_stop(start, duration, target=goal.target, limits=LIMITS)
        rows.append(plan_row("planned", plan, joints, LIMITS))
        robust = plan_stop(start, duration, target=goal.target, limits=LIMITS, stiffness_pct=10.0)
        rows.append(plan_row("planned, robust ±10 %", robust, joints, LIMITS))
        shortest, spent = min_time(start, goal.target, LIMITS, fastest.t_stop, duration, rows[0]["nominal_mm"] / 30e3)
        rows.append(plan_row("planned, minimum time", shortest, joints, LIMITS))
        rows[-1]["wall_time_s"] = spent
        cases = [fastest, slowed, shaped, plan.scenario, robust.scenario, shortest.scenario]
        folder = Path(logs or tempfile.mkdtemp())
        for row, case in zip(rows, cases):
            name = row["motion"].replace(" ", "_").replace(",", "").replace("±", "")
            row["replay_residual_mNm"] = 1e3 * torque_metric(case, folder / f"{task}_{name}.log.csv")
        result[task] = dict(
            start_q5=q5,
            move_m=list(move),
            target=goal.target,
            position_error_m=goal.position_error,
            orientation_error_rad=goal.orientation_error,
            ik_time_s=ik_time,
            tip_axis="xyz"[start.vertical],
            rows=rows,
        )
        print(task, json.dumps(result[task]["rows"][-3:], default=float)[:300], flush=True)
    figure(result, out)
    with open(f"{out}/planning_panda.json", "w") as fh:
        json.dump(result, fh, indent=1, default=float)
    table(result)


def figure(result, out):
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharey=True)
    styles = {
        "time-optimal": ("k", "-"),
        "ZV-shaped": ("tab:orange", "-"),
        "planned": ("tab:blue", "-"),
        "planned, robust ±10 %": ("tab:green", "-"),
    }
    for ax, (task, record) in zip(axes, result.items()):
        for row in record["rows"]:
            if row["motion"] in styles:
                color, line = styles[row["motion"]]
                label = f"{row['motion']} ({row['duration_s']:.3f} s)"
                ax.semilogy(SCALES, row["curve_mm"], color=color, ls=line, marker="o", ms=3, label=label)
        ax.set_title(f"{task}: clamp moved by {tuple(record['move_m'])} m")
        ax.set_xlabel("true stiffness / identified")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("residual tip range (mm)")
    fig.tight_layout()
    fig.savefig(f"{out}/planning_panda.png", dpi=120)


def table(result):
    print(
        "| task | motion | duration (s) | nominal (mm) | worst ±10 % (mm) | energy (J) | worst energy (J) "
        "| replay (mN·m) | peak v/a/j ÷ limit | planning (s) |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---|---:|")
    for task, record in result.items():
        for row in record["rows"]:
            p = row["peaks"]
            wall = "" if row["wall_time_s"] is None else f"{row['wall_time_s']:.1f}"
            print(
                f"| {task} | {row['motion']} | {row['duration_s']:.4f} | {row['nominal_mm']:.4g} "
                f"| {row['worst_mm']:.4g} | {row['energy_J']:.3g} | {row['worst_energy_J']:.3g} "
                f"| {row['replay_residual_mNm']:.4g} "
                f"| {p['velocity']:.3f} / {p['acceleration']:.3f} / {p['jerk']:.3f} | {wall} |"
            )


LIMITS = read_limits(Path(__file__).with_name("panda_limits.toml"), load_scenario("panda-strip"), range(7))

if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else None)
