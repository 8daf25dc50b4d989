"""Point-to-point tasks of the panda-strip model (`rfemb.analysis._ik`, `_plan_task`, `_plan_baseline`).

* Inverse kinematics of the clamp frame for the ICRA study's three tasks: the target reached to
  1e-9 m and rad, within the URDF's position bounds, with the least joint change (no other
  solution found nearby is closer to the start).
* The baselines: the time-optimal profile within the limits at 1 kHz and minimum-time (a linear
  program on a grid of 300 steps finds no motion 1 % shorter), the ZV-shaped one within the same limits.
* A Panda plan at the study's shortest duration against the time-optimal baseline, its log read
  back by `rfemb replay`'s reader; the CLI's one-line errors.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from conftest import assert_one_line_error
from rfemb._errors import ModelError
from rfemb.analysis import (
    Limits,
    double_s,
    frame_target,
    held_at,
    min_jerk_drives,
    motion_scenario,
    time_optimal_drives,
    zv_drives,
)
from rfemb.analysis._ik import frame_pose, solve_frame
from rfemb.analysis._plan import VERIFY
from rfemb.analysis._plan_baseline import jerk_profile
from rfemb.cli import main
from rfemb.io import load_scenario, read_robot_log, write_robot_log

PI = math.pi
LIMITS_FILE = Path(__file__).parents[1] / "examples" / "panda_limits.toml"
BOUNDS = np.array(
    [[-2.8973, 2.8973], [-1.7628, 1.7628], [-2.8973, 2.8973], [-3.0718, -0.0698], [-2.8973, 2.8973], [-0.0175, 3.7525]]
    + [[-2.8973, 2.8973]]
)
PANDA = Limits(
    velocity=[2.175] * 4 + [2.61] * 3,
    acceleration=[15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0],
    jerk=0.05 * np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]),
    position=BOUNDS,
)
TASKS = {  # q5 of the start, Δp (m), the configuration whose clamp orientation ends the task
    "T1": (-PI / 2, (-0.2, 0.0, 0.0), None),
    "T2": (0.0, (0.2, 0.0, -0.2), None),
    "T3": (PI / 2, (0.2, 0.0, -0.2), [-PI / 2, -PI / 6, 0.0, -2 * PI / 3, 0.0, PI / 2, 3 * PI / 4]),
}


def start_pose(q5: float) -> list:
    return [-PI / 2, -PI / 6, 0.0, -2 * PI / 3, q5, PI / 2, PI / 4]


@pytest.fixture(scope="module")
def panda():
    return load_scenario("panda-strip")


def task(panda, name):
    q5, move, orientation = TASKS[name]
    start = held_at(panda, dict(enumerate(start_pose(q5))))
    return start, frame_target(start, "clamp", move, orientation_at=orientation, bounds=BOUNDS)


@pytest.mark.parametrize("name", sorted(TASKS))
def test_inverse_kinematics_reaches_the_clamp_target(panda, name):
    start, solved = task(panda, name)
    q5, move, orientation = TASKS[name]
    q0 = solved.solution.q.copy()
    q0[:7] = start_pose(q5)
    p0, R0 = frame_pose(panda.model, q0, "clamp")
    p1, R1 = frame_pose(panda.model, solved.solution.q, "clamp")
    if orientation is not None:
        q_ref = q0.copy()
        q_ref[:7] = orientation
        R0 = frame_pose(panda.model, q_ref, "clamp")[1]
    assert np.abs(p1 - p0 - np.array(move)).max() <= 1e-9
    angle = math.acos(min(1.0, (np.trace(R1 @ R0.T) - 1.0) / 2.0))
    assert angle <= 1e-6 and solved.orientation_error <= 1e-9 and solved.position_error <= 1e-9
    end = np.array(list(solved.target.values()))
    assert ((end >= BOUNDS[:, 0]) & (end <= BOUNDS[:, 1])).all()
    # the least change (no bound active): q - q0 = Jᵀλ, orthogonal to the arm's self-motion (J's null space)
    J = _task_jacobian(panda.model, solved.solution.q)
    self_motion = np.linalg.svd(J)[2][-1]
    change = end - np.array(start_pose(q5))
    assert abs(self_motion @ change) <= 1e-6 * np.linalg.norm(change)


def _task_jacobian(model, q, step=1e-6):
    """(6, 7) the clamp's position and orientation (rotation vector) against joints 1-7, central differences."""
    from scipy.spatial.transform import Rotation

    p, R = frame_pose(model, q, "clamp")
    columns = []
    for j in range(7):
        ends = []
        for sign in (1.0, -1.0):
            probe = q.copy()
            probe[j] += sign * step
            pj, Rj = frame_pose(model, probe, "clamp")
            ends.append(np.concatenate([pj - p, Rotation.from_matrix(Rj @ R.T).as_rotvec()]))
        columns.append((ends[0] - ends[1]) / (2 * step))
    return np.array(columns).T


def test_inverse_kinematics_out_of_reach(panda):
    start = held_at(panda, dict(enumerate(start_pose(0.0))))
    with pytest.raises(ModelError, match="cannot reach"):
        frame_target(start, "clamp", (2.0, 0.0, 0.0), bounds=BOUNDS)
    with pytest.raises(ModelError, match="unknown frame"):
        frame_target(start, "gripper9", (0.1, 0.0, 0.0))
    with pytest.raises(ModelError, match="orientation_at"):
        frame_target(start, "clamp", (0.1, 0.0, 0.0), orientation_at=[0.0, 1.0])


def test_inverse_kinematics_counts_only_the_joints_on_the_frames_chain(panda):
    """Three arm joints and a beam SDE (below the clamp, so it cannot move it) out of reach: the message counts
    the 3 joints that move the frame, not the 4 given."""
    model = panda.model
    q = np.zeros(model.n)
    sde = int(panda.system.free[0])
    p, R = frame_pose(model, q, "clamp")
    with pytest.raises(ModelError, match="with 3 joints on its chain for its 6"):
        solve_frame(model, q, "clamp", p + 2.0, R, joints=(0, 1, 2, sde))


def test_double_s_is_minimum_time():
    """The closed form against a linear program: no piecewise-constant jerk on 300 equal steps reaches 1
    from rest to rest within the bounds (at the grid's nodes) in 1 % less time."""
    from scipy.optimize import linprog

    for V, A, J in ((2.0, 4.0, 40.0), (0.5, 40.0, 100.0), (10.0, 1.0, 5.0), (10.0, 10.0, 30.0)):
        breaks, jerks = double_s(V, A, J)
        c = jerk_profile(breaks, jerks)
        t = np.linspace(0.0, breaks[-1], 2001)
        piece = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, jerks.size - 1)
        x = t - breaks[piece]
        s = sum(c[k, piece] * x ** (3 - k) for k in range(4))
        v = sum((3 - k) * c[k, piece] * x ** (2 - k) for k in range(3))
        a = 6 * c[0, piece] * x + 2 * c[1, piece]
        assert s[-1] == pytest.approx(1.0, abs=1e-12) and abs(v[-1]) <= 1e-12 and abs(a[-1]) <= 1e-12
        assert v.max() <= V * (1 + 1e-12) and np.abs(a).max() <= A * (1 + 1e-12) and np.abs(jerks).max() <= J
        assert max(v.max() / V, np.abs(a).max() / A) >= 1 - 1e-9 or breaks.size == 5  # a bound is reached
        n = 300
        h = 0.99 * breaks[-1] / n
        # state (s, v, a) after each step of constant jerk u_k: linear in u
        d = np.subtract.outer(np.arange(n), np.arange(n)) * h  # (i - k) h
        lower = d >= 0
        Am = np.where(lower, h, 0.0)
        Vm = np.where(lower, h * d + h * h / 2, 0.0)
        S = np.where(lower, h * d * d / 2 + h * h * d / 2 + h**3 / 6, 0.0)
        A_ub = np.vstack([Vm, -Vm, Am, -Am])
        b_ub = np.concatenate([np.full(2 * n, V), np.full(2 * n, A)])
        found = linprog(
            np.zeros(n),
            A_ub=A_ub,
            b_ub=b_ub,
            A_eq=np.vstack([S[-1], Vm[-1], Am[-1]]),
            b_eq=[1.0, 0.0, 0.0],
            bounds=[(-J, J)] * n,
            method="highs",
        )
        assert found.status == 2  # infeasible


@pytest.mark.parametrize("name", sorted(TASKS))
def test_baselines_keep_the_limits_at_1_khz(panda, name):
    start, solved = task(panda, name)
    for drives in (time_optimal_drives(start, solved.target, PANDA), zv_drives(start, solved.target, PANDA)):
        case = motion_scenario(start, drives)
        t = np.arange(0.0, case.t_stop + 1e-3, 1e-3)
        for i, j in enumerate(sorted(drives)):
            q, qd, qdd = drives[j](t)
            jerk = np.diff(qdd) / 1e-3
            assert np.abs(qd).max() <= PANDA.velocity[i] * (1 + 1e-9)
            assert np.abs(qdd).max() <= PANDA.acceleration[i] * (1 + 1e-9)
            assert np.abs(jerk).max() <= PANDA.jerk[i] * (1 + 1e-6)
            assert q[-1] == pytest.approx(solved.target[j], abs=1e-12) and abs(qd[-1]) <= 1e-12
    fastest = time_optimal_drives(start, solved.target, PANDA)
    peaks = []
    t = np.linspace(0.0, motion_scenario(start, fastest).t_stop, 20001)
    for i, j in enumerate(sorted(fastest)):
        _, qd, qdd = fastest[j](t)
        peaks += [np.abs(qd).max() / PANDA.velocity[i], np.abs(qdd).max() / PANDA.acceleration[i]]
    assert max(peaks) >= 1 - 1e-6  # the limiting joint's speed or acceleration bound is reached


def test_cli_plan_to_frame_bad_input(capsys):
    frame = ["plan", "panda-strip", "--to-frame", "clamp"]
    assert_one_line_error([*frame, "--move", "0.1", "0", "0"], "--to-frame needs --duration", capsys)
    assert_one_line_error([*frame, "--duration", "0.5"], "--to-frame needs --move", capsys)
    assert_one_line_error(["plan", "panda-strip", "--move", "0.1", "0", "0"], "--move needs --to-frame", capsys)
    assert_one_line_error(
        ["plan", "panda-strip", "--from", "panda_joint5=0.1", "--duration", "0.5"], "--from needs --to", capsys
    )
    move = [*frame, "--move", "0.1", "0", "0", "--duration", "0.5"]
    assert_one_line_error([*move, "--orientation-at", "0", "1"], "--orientation-at: expected 7 positions", capsys)
    assert_one_line_error(
        ["plan", "panda-strip", "--to-frame", "hand", "--move", "0.1", "0", "0", "--duration", "0.5"],
        "--to-frame: unknown frame 'hand'",
        capsys,
    )
    assert_one_line_error([*move, "--from", "clamp9=1"], "--from: expected JOINT=VALUE", capsys)
    assert_one_line_error(
        ["plan", "panda-strip", "--to-frame", "clamp", "--move", "3", "0", "0", "--duration", "0.5"],
        "cannot reach",
        capsys,
    )


def test_cli_plan_bad_position_limits(tmp_path, capsys):
    path = tmp_path / "limits.toml"
    path.write_text("position = { panda_joint1 = [1.0, -1.0] }\n")
    argv = ["plan", "panda-strip", "--to-frame", "clamp", "--move", "0.1", "0", "0", "--duration", "0.5"]
    assert_one_line_error([*argv, "--limits", str(path)], "position: expected finite lower < upper", capsys)
    path.write_text("position = 1.0\n")
    assert_one_line_error([*argv, "--limits", str(path)], "position: expected [lower, upper]", capsys)


def test_cli_plan_refuses_a_duration_below_the_time_optimal_motion(capsys):
    """A --duration shorter than the time-optimal motion within the limits (0.296 s for this move) cannot meet
    them: refused before any simulation, with the minimum time."""
    argv = ["plan", "panda-strip", "--to", "panda_joint4=-1.8944", "panda_joint2=-0.4236", "--duration", "0.2"]
    message = "--duration 0.2 s is shorter than the time-optimal motion within the limits (0.296125 s)"
    assert_one_line_error([*argv, "--limits", str(LIMITS_FILE)], message, capsys)


@pytest.mark.slow
def test_cli_plans_task_1_below_the_time_optimal_and_replay_reads_it(panda, tmp_path, capsys):
    """T1 at the study's shortest duration, 0.44 s, under the Panda's limits (the limits file): the
    plan leaves ≤ 1/30 of the time-optimal motion's residual (slowed down to 0.44 s; its minimum time
    0.418 s), keeps the limits at 1 kHz, and `rfemb replay` reads its log: the torque residual it
    predicts is ≤ 1/30 of the slowed time-optimal motion's too."""
    log = tmp_path / "t1.log.csv"
    start = [f"panda_joint{i + 1}={q!r}" for i, q in enumerate(start_pose(-PI / 2))]  # the model's are rounded
    argv = ["plan", "panda-strip", "--from", *start, "--to-frame", "clamp"]
    argv += ["--move", "-0.2", "0", "0", "--duration", "0.44", "--limits", str(LIMITS_FILE)]
    assert main([*argv, "--out", str(log), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["cartesian"]["position_error_m"] <= 1e-9 and summary["tip_axis"] == "x"
    start, solved = task(panda, "T1")
    baseline = motion_scenario(start, time_optimal_drives(start, solved.target, PANDA, duration=0.44))
    baseline = dataclasses.replace(baseline, vertical=0)
    reference = baseline.residual(baseline.simulate(**VERIFY), joints=()).tip_range
    assert summary["same_duration_reference_residual_tip_range_mm"] == pytest.approx(reference * 1e3, rel=1e-12)
    assert summary["residual_tip_range_mm"] * 1e-3 <= reference / 30.0
    assert main(["replay", "panda-strip", str(log), "--json"]) == 0  # the log replayed: the beam rings less
    replayed = json.loads(capsys.readouterr().out)["logs"][0]["predicted"]["residual_Nm"]
    write_robot_log(tmp_path / "fastest.log.csv", baseline, 1000.0)
    assert main(["replay", "panda-strip", str(tmp_path / "fastest.log.csv"), "--json"]) == 0
    assert replayed <= json.loads(capsys.readouterr().out)["logs"][0]["predicted"]["residual_Nm"] / 30.0
    record = read_robot_log(log)
    assert record.joints == 7 and record.t[-1] >= 0.44 + 5.1
    for i, name in enumerate(f"panda_joint{k}" for k in range(1, 8)):
        assert record.q_d[-1, i] == pytest.approx(summary["cartesian"]["target"][name], abs=1e-12)
        qd = record.dq_d[:, i]
        assert np.abs(qd).max() <= PANDA.velocity[i] * (1 + 1e-9)
        qdd = np.diff(qd) / np.diff(record.t)
        assert np.abs(qdd).max() <= PANDA.acceleration[i] * (1 + 1e-6)


@pytest.mark.slow
def test_cli_plan_min_time_of_a_joint_motion_within_the_panda_limits(capsys):
    """`--to ... --min-time` with the whole robot's limits file (joints not moved are ignored): the bisection
    runs from the time-optimal motion's duration up, and the plan found meets the residual target."""
    argv = ["plan", "panda-strip", "--to", "panda_joint4=-1.8944", "panda_joint2=-0.4236", "--min-time"]
    assert main([*argv, "--target", "1.0", "--limits", str(LIMITS_FILE), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    start = load_scenario("panda-strip")
    target = {3: -1.8944, 1: -0.4236}
    limits = Limits(velocity=[2.175] * 2, acceleration=[7.5, 12.5], jerk=[187.5, 312.5])
    fastest = motion_scenario(start, time_optimal_drives(start, target, limits)).t_stop
    assert fastest <= summary["duration_s"] <= 2.0 * fastest
    assert summary["residual_tip_range_mm"] <= 1.0


@pytest.mark.slow
def test_zv_shaping_cancels_most_of_the_time_optimal_motions_vibration(panda):
    """T2 on the nominal model: the ZV-shaped motion, half a damped period longer, leaves ≤ 1/20 of the
    time-optimal motion's residual (measured 1/60 on the identified model: the first mode is the ringing)."""
    start, solved = task(panda, "T2")
    ranges = []
    for drives in (time_optimal_drives(start, solved.target, PANDA), zv_drives(start, solved.target, PANDA)):
        case = motion_scenario(start, drives)
        ranges.append(case.residual(case.simulate(**VERIFY), joints=()).tip_range)
    assert ranges[1] <= ranges[0] / 20.0


def test_the_minimum_jerk_motion_is_the_quintic_from_rest_to_rest():
    scenario = load_scenario("panda-strip")
    j = scenario.model.joint_index("panda_joint4")
    q0 = scenario.drives[j].value
    drive = min_jerk_drives(scenario, {j: q0 + 0.2}, 0.5)[j]
    q, qd, qdd = drive(np.array([0.0, 0.25, 0.5]))
    np.testing.assert_allclose(q, [q0, q0 + 0.1, q0 + 0.2], rtol=0, atol=1e-15)
    np.testing.assert_allclose(qd, [0.0, 1.875 * 0.2 / 0.5, 0.0], rtol=0, atol=1e-13)  # peak speed 15/8 Δq/T
    np.testing.assert_allclose(qdd[[0, 2]], 0.0, atol=1e-12)
    with pytest.raises(ModelError, match="duration"):
        min_jerk_drives(scenario, {j: q0 + 0.2}, 0.0)
