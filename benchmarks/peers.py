"""Peer libraries for the benchmarks: the same rfemb tree in MuJoCo and in Exudyn.

Every rfemb :class:`~rfemb.model.Model` is mapped one to one (no scenario-specific code):

* **MuJoCo** (:func:`to_mujoco`): the MJCF of :func:`rfemb.io.to_mjcf` (nested bodies,
  hinge/slide joints with the model's spring-dampers, full inertias, a site per frame,
  gravity; massless connectors merged into their only child, which is exact, or with
  ``massless="tiny"`` 1e-9 kg / 1e-12 kg·m² stand-ins on every massless body; see that
  module). Driven joints follow their reference through one ``general`` actuator each,
  force = kp (q_ref - q) + kv (q'_ref - q') (gain 1 on ctrl = kp q_ref + kv q'_ref, affine
  bias -kp q - kv q'); ``implicitfast`` treats the kv term and the joint dampers implicitly.
* **Exudyn** (:func:`to_exudyn`): one ``ObjectKinematicTree`` (minimal coordinates, same
  joint order as rfemb). Joint axes that are not +x/+y/+z get a rotated link frame through
  ``jointTransformations`` (COMs and inertias are then rotated into it). The SDE
  spring-dampers are the kinematic tree's own PD terms (P = k, D = c, offsets = rest, 0).
  Driven joints are prescribed either exactly, by a ``CoordinateConstraint`` per joint whose
  offset user function returns q_ref(t) (index-3 constraint, default), or by high-gain PD
  terms whose offsets are moved to the reference in a pre-step user function.

Both simulations start from rfemb's initial equilibrium and report the residual tip range
with the definition of :mod:`rfemb.analysis._metrics` (peak-to-peak of the tip's vertical coordinate
over ``scenario.window``), taken from the per-step samples with every extremum refined by
a parabola through its neighbours.

Verified (:func:`check_mujoco`, :func:`check_exudyn`, random states, both scenarios and
random trees with oblique axes, prismatic joints and massless connectors; MuJoCo also in
``tests/test_mjcf.py``): M, bias, spring-damper forces and frame positions equal rfemb's
to ~1e-15 relative. With 1e-9 kg stand-ins instead of
merging (spatial scenario) MuJoCo's M differs from the massless model by ~8e-10 and its
bias by ~2e-9 relative (round-off again against rfemb given the same stand-ins).

Findings on the planar scenario (c = 1):

* MuJoCo ``implicitfast`` is unstable above dt ≈ 1.85e-4 s whatever the actuator gains
  (kp 1e5..1e9): the SDE springs are explicit in MuJoCo (only velocity terms are implicit)
  and the stiffest SDE mode is ~19,900 rad/s. At dt = 1.8e-4 s the residual is within
  0.05 % (Δt_b = 0.509 s) and 0.21 % (0.469 s) of the converged reference; as dt → 0 it
  tends to ~+0.1 % at 0.469 s (the finite-gain tracking, ~7e-8 rad). ``RK4`` and ``Euler``
  diverge with these gains; kp = 1e10, kv = 1e7 diverges at any dt tried. The reference
  must be taken at the step's start (taking it half a step later costs 3-15 %).
* Exudyn generalized-α is second order; its error at a given h is much larger for
  Δt_b = 0.469 s (where the braking nearly cancels the vibration) than for 0.509 s.
  The "pd" drive with kp = 1e9 needs a Newton tolerance ≥ 1e-7 (relative residuals stall
  near 2e-8), and is less accurate than the exact constraint (+4.1 % vs +3.2 % at 1e-3 s).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from rfemb.dynamics import mass_matrix_and_bias
from rfemb.integrate._simulate import PartitionedSystem, initial_equilibrium
from rfemb.io import exported_model, to_mjcf
from rfemb.model import JointKind, Model


# --------------------------------------------------------------------------------------
# shared helpers
# --------------------------------------------------------------------------------------
def initial_state(scenario) -> tuple[np.ndarray, np.ndarray]:
    """Full q, q' (n,) at t = 0: driven joints at their drives' values, SDEs at rfemb's
    initial equilibrium (:func:`rfemb.integrate._simulate.initial_equilibrium`), at rest."""
    system = PartitionedSystem(scenario.model, scenario.drives)
    q_f = initial_equilibrium(system)
    q, qd, _ = system.full_state(0.0, q_f, np.zeros(system.free.size), 1e-12)
    return q, qd


def _refined_extremum(t: np.ndarray, y: np.ndarray, k: int) -> float:
    """Value at the vertex of the parabola through samples k-1, k, k+1 (or y[k] at an end)."""
    if k == 0 or k == y.size - 1:
        return float(y[k])
    h0, h1 = t[k] - t[k - 1], t[k + 1] - t[k]
    y0, y1, y2 = y[k - 1], y[k], y[k + 1]
    d0, d1 = (y1 - y0) / h0, (y2 - y1) / h1
    curv = (d1 - d0) / (h0 + h1)  # half the second derivative
    if curv == 0.0:
        return float(y1)
    slope = d0 + curv * h0  # first derivative at t[k]
    return float(y1 - slope**2 / (4.0 * curv))


def residual_range(t: np.ndarray, y: np.ndarray, window: tuple[float, float]) -> float:
    """Peak-to-peak of samples y(t) over `window` (both ends included up to 1e-9 s),
    the global max and min refined by parabolic interpolation."""
    sel = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    ts, ys = t[sel], y[sel]
    return _refined_extremum(ts, ys, int(np.argmax(ys))) - _refined_extremum(ts, ys, int(np.argmin(ys)))


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max |b|."""
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def _random_states(model: Model, count: int, seed: int):
    """`count` random (q, q') pairs, angles and rates of order one."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.uniform(-1.0, 1.0, model.n), rng.uniform(-2.0, 2.0, model.n)


# --------------------------------------------------------------------------------------
# MuJoCo
# --------------------------------------------------------------------------------------
def to_mujoco(
    model: Model,
    driven=(),
    *,
    kp: float = 1e9,
    kv: float = 1e6,
    timestep: float = 1.5e-4,
    integrator: str = "implicitfast",
    massless: str = "merge",
):
    """``mujoco.MjModel`` of `model` (:func:`rfemb.io.to_mjcf` with these options; `driven`
    joints get the PD actuators) and the coordinate map.

    Returns:
      (MjModel, order (n,) int): MuJoCo's dof k is rfemb joint ``order[k]``
      (``qpos = q[order]``); actuator k drives ``driven[k]`` (sorted).
    """
    import mujoco

    mj = mujoco.MjModel.from_xml_string(
        to_mjcf(model, driven=driven, kp=kp, kv=kv, timestep=timestep, integrator=integrator, massless=massless)
    )
    order = np.array([model.names.index(mj.joint(k).name) for k in range(mj.njnt)], dtype=np.intp)
    return mj, order


def _mujoco_errors(model: Model, reference: Model, massless: str, count: int, seed: int) -> dict:
    """Largest relative errors of MuJoCo's M, bias and frame positions against `reference`."""
    import mujoco

    from rfemb.dynamics import frame_position

    mj, order = to_mujoco(model, massless=massless)
    d = mujoco.MjData(mj)
    M_mj = np.zeros((mj.nv, mj.nv))
    err = {"M": 0.0, "bias": 0.0, "passive": 0.0, "frames": 0.0}
    for q, qd in _random_states(model, count, seed):
        d.qpos[:], d.qvel[:] = q[order], qd[order]
        mujoco.mj_forward(mj, d)
        mujoco.mj_fullM(mj, d, M_mj)
        M, F = mass_matrix_and_bias(reference, q, qd)
        err["M"] = max(err["M"], _relative(M_mj, M[np.ix_(order, order)]))
        err["bias"] = max(err["bias"], _relative(d.qfrc_bias, F[order]))
        err["passive"] = max(err["passive"], _relative(d.qfrc_passive, reference.spring_damper_forces(q, qd)[order]))
        for name in model.frames:
            site = d.site(name).xpos
            err["frames"] = max(err["frames"], _relative(site, frame_position(reference, q, name)))
    return err


def check_mujoco(model: Model, *, count: int = 20, seed: int = 1) -> dict:
    """Largest relative errors max|X_mj - X_rfemb| / max|X_rfemb| of MuJoCo's mass matrix
    (``mj_fullM`` after ``mj_forward``), bias (``qfrc_bias``: gravity + Coriolis, no springs
    or dampers), passive forces (``qfrc_passive``: the joint spring-dampers) and site
    positions against rfemb, over `count` random states.

    Keys: "M", "bias", "passive", "frames" for the default (merged) MJCF; if the model has
    massless bodies also "tiny_vs_model" (1e-9 kg stand-ins against the true model: the
    effect of the stand-ins) and "tiny_vs_tiny" (against rfemb given the same stand-ins,
    :func:`rfemb.io.exported_model`).
    """
    out = _mujoco_errors(model, model, "merge", count, seed)
    if (model.mass == 0.0).any():
        out["tiny_vs_model"] = _mujoco_errors(model, model, "tiny", count, seed)
        out["tiny_vs_tiny"] = _mujoco_errors(model, exported_model(model, massless="tiny"), "tiny", count, seed)
    return out


def _drive_table(scenario, times: np.ndarray) -> np.ndarray:
    """(len(times), 2, k): q_ref, q'_ref of the driven joints at `times` (sorted drives)."""
    system = PartitionedSystem(scenario.model, scenario.drives)
    out = np.empty((times.size, 2, system.driven.size))
    for m, t in enumerate(times):
        out[m] = system.driven_motion(float(t))[:2]
    return out


def simulate_mujoco(
    scenario, dt: float, *, kp: float = 1e9, kv: float = 1e6, integrator: str = "implicitfast", ref_shift: float = 0.0
) -> dict:
    """Run `scenario` in MuJoCo with fixed step `dt` (s); the drives are realised by the
    high-gain actuators tracking the scenario's drives (reference taken at t + ref_shift·dt
    for a step starting at t).

    The references (ctrl = kp q_ref + kv q'_ref per step) are tabulated before the loop.

    Returns dict: tip_range (m, residual over ``scenario.window``), wall_time (s, the
    stepping loop only: no model build, initial equilibrium or reference table), cpu_time
    (process time of the same loop), steps,
    dt, stable (False when MuJoCo flagged a diverging qacc/qvel/qpos and reset the state;
    then tip_range is NaN), tracking (largest |q - q_ref| of the driven joints, rad).
    """
    import mujoco

    system = PartitionedSystem(scenario.model, scenario.drives)
    driven = system.driven
    mj, order = to_mujoco(scenario.model, driven, kp=kp, kv=kv, timestep=dt, integrator=integrator)
    d = mujoco.MjData(mj)
    q0, qd0 = initial_state(scenario)
    d.qpos[:], d.qvel[:] = q0[order], qd0[order]
    steps = math.ceil(scenario.t_end / dt - 1e-9) + 1  # samples reach t_end
    site = mj.site(scenario.tip_frame).id
    dof = np.array([list(order).index(j) for j in driven])
    gains = np.array([kp, kv])
    times = np.arange(steps) * dt
    ctrl = np.einsum("s,msk->mk", gains, _drive_table(scenario, times + ref_shift * dt))
    tip = np.empty(steps)
    q_act = np.empty((steps, driven.size))
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: None)  # no MUJOCO_LOG.TXT; divergence checked below
    try:
        start, cpu = time.perf_counter(), time.process_time()
        for m in range(steps):
            d.ctrl[:] = ctrl[m]
            mujoco.mj_step(mj, d)  # kinematics (site_xpos) are those of the step's start
            tip[m] = d.site_xpos[site, scenario.vertical]
            q_act[m] = d.qpos[dof]
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    finally:
        mujoco.set_mju_user_warning(previous)
    # MuJoCo resets the state when it detects a diverging simulation: report that as failure
    bad = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQPOS)
    stable = all(d.warning[w].number == 0 for w in bad)
    tracking = np.abs(q_act[:-1] - _drive_table(scenario, times[1:])[:, 0]).max()
    tip_range = residual_range(times, tip, scenario.window) if stable else math.nan
    return {
        "tip_range": tip_range,
        "wall_time": wall,
        "cpu_time": cpu,
        "steps": steps,
        "dt": dt,
        "stable": bool(stable),
        "tracking": float(tracking) if stable else math.nan,
    }


# --------------------------------------------------------------------------------------
# Exudyn
# --------------------------------------------------------------------------------------
def _link_frame(axis: np.ndarray) -> tuple[np.ndarray, int]:
    """(A, k): the link frame's orientation A (3, 3) at q = 0 relative to the world and the
    local axis index k (0 = x, 1 = y, 2 = z) with A[:, k] = axis; A = I for +x, +y, +z."""
    for k in range(3):
        if np.allclose(axis, np.eye(3)[k], atol=1e-14):
            return np.eye(3), k
    z = axis / np.linalg.norm(axis)
    helper = np.eye(3)[int(np.argmin(np.abs(z)))]
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z]), 2


@dataclass
class ExudynModel:
    """An Exudyn system holding one rfemb tree.

    Attributes: SC, mbs: the SystemContainer and MainSystem (assembled).  tree: object
    index of the ObjectKinematicTree.  node: its NodeGenericODE2 (coordinate i = rfemb
    joint i).  frames: rfemb frame name -> (link, local position).  driven: joint indices.
    drive: "constraint" or "pd".  constraints: driven joint -> CoordinateConstraint index.
    """

    SC: object
    mbs: object
    tree: int
    node: int
    frames: dict
    driven: np.ndarray
    drive: str
    constraints: dict


def _tree_parameters(model: Model) -> tuple[dict, dict]:
    """Keyword arguments of ObjectKinematicTree for `model` (no controls) and the frames in
    link coordinates."""
    import exudyn as exu

    types = {
        (JointKind.REVOLUTE, 0): exu.JointType.RevoluteX,
        (JointKind.REVOLUTE, 1): exu.JointType.RevoluteY,
        (JointKind.REVOLUTE, 2): exu.JointType.RevoluteZ,
        (JointKind.PRISMATIC, 0): exu.JointType.PrismaticX,
        (JointKind.PRISMATIC, 1): exu.JointType.PrismaticY,
        (JointKind.PRISMATIC, 2): exu.JointType.PrismaticZ,
    }
    A, kinds = [], []
    for i in range(model.n):
        Ai, k = _link_frame(np.asarray(model.axis[i], float))
        A.append(Ai)
        kinds.append(types[(JointKind(int(model.kind[i])), k)])
    parent_A = [np.eye(3) if p < 0 else A[p] for p in model.parent]
    kwargs = dict(
        jointTypes=kinds,
        linkParents=[int(p) for p in model.parent],
        jointTransformations=exu.Matrix3DList([Ap.T @ Ai for Ap, Ai in zip(parent_A, A)]),
        jointOffsets=exu.Vector3DList([Ap.T @ o for Ap, o in zip(parent_A, model.origin)]),
        linkCOMs=exu.Vector3DList([Ai.T @ c for Ai, c in zip(A, model.com)]),
        linkInertiasCOM=exu.Matrix3DList([Ai.T @ I @ Ai for Ai, I in zip(A, model.inertia)]),
        linkMasses=[float(m) for m in model.mass],
        gravity=[float(g) for g in model.gravity],
    )
    frames = {name: (int(b), A[b].T @ p) for name, (b, p) in model.frames.items()}
    return kwargs, frames


def to_exudyn(
    model: Model,
    driven=(),
    *,
    q0=None,
    qd0=None,
    drive: str = "constraint",
    kp: float = 1e9,
    kv: float = 1e6,
    reference=None,
    lead: float = 0.0,
) -> ExudynModel:
    """Exudyn model of `model` (see the module docstring), assembled.

    Args:
      driven: joint indices prescribed by `reference(t) -> (q_ref (k,), q'_ref (k,))`.
      q0, qd0: (n,) initial coordinates and rates (default zero).
      drive: "constraint" (exact: CoordinateConstraint, offset user function = q_ref(t);
        the constrained joint's P, D are zero) or "pd" (P = kp, D = kv on the driven joints,
        offsets moved to the reference at time t + `lead` by a preStepUserFunction; Exudyn
        calls it with the step's end time t, where the implicit solver evaluates the forces).
    """
    import exudyn as exu
    from exudyn.itemInterface import (
        MarkerNodeCoordinate,
        NodeGenericODE2,
        NodePointGround,
        ObjectConnectorCoordinate,
        ObjectKinematicTree,
    )

    if drive not in ("constraint", "pd"):
        raise ValueError(f"drive must be 'constraint' or 'pd', got {drive!r}")
    n, driven = model.n, np.asarray(driven, dtype=np.intp)
    q0 = np.zeros(n) if q0 is None else np.asarray(q0, float)
    qd0 = np.zeros(n) if qd0 is None else np.asarray(qd0, float)
    P, D = np.array(model.stiffness, float), np.array(model.damping, float)
    P[driven], D[driven] = (kp, kv) if drive == "pd" else (0.0, 0.0)
    offsets = np.array(model.rest, float)
    offsets[driven] = q0[driven]
    velocity_offsets = np.zeros(n)
    velocity_offsets[driven] = qd0[driven]
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    node = mbs.AddNode(
        NodeGenericODE2(
            referenceCoordinates=[0.0] * n,
            initialCoordinates=list(q0),
            initialCoordinates_t=list(qd0),
            numberOfODE2Coordinates=n,
        )
    )
    kwargs, frames = _tree_parameters(model)
    tree = mbs.AddObject(
        ObjectKinematicTree(
            nodeNumber=node,
            jointPControlVector=list(P),
            jointDControlVector=list(D),
            jointPositionOffsetVector=list(offsets),
            jointVelocityOffsetVector=list(velocity_offsets),
            **kwargs,
        )
    )
    constraints = {}
    if driven.size and drive == "constraint":
        ground = mbs.AddNode(NodePointGround())
        m_ground = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))
        for k, j in enumerate(driven):
            m_joint = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=node, coordinate=int(j)))
            offset = (lambda mbs_, t, item, l_off, k=k: float(reference(t)[0][k])) if reference else 0
            constraints[int(j)] = mbs.AddObject(
                ObjectConnectorCoordinate(
                    markerNumbers=[m_ground, m_joint], offset=float(q0[j]), offsetUserFunction=offset
                )
            )
    elif driven.size and reference is not None:

        def pre_step(mbs_, t):
            q_ref, qd_ref = reference(t + lead)
            offsets[driven], velocity_offsets[driven] = q_ref, qd_ref
            mbs_.SetObjectParameter(tree, "jointPositionOffsetVector", offsets)
            mbs_.SetObjectParameter(tree, "jointVelocityOffsetVector", velocity_offsets)
            return True

        mbs.SetPreStepUserFunction(pre_step)
    mbs.Assemble()
    return ExudynModel(SC, mbs, tree, node, frames, driven, drive, constraints)


def _exudyn_mass_and_rhs(em: ExudynModel, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exudyn's mass matrix (n, n) and ODE2 right-hand side (n,) at (q, q')."""
    import exudyn as exu

    mbs = em.mbs
    for cfg in (exu.ConfigurationType.Current, exu.ConfigurationType.Initial):
        mbs.systemData.SetODE2Coordinates(list(q), configuration=cfg)
        mbs.systemData.SetODE2Coordinates_t(list(qd), configuration=cfg)
    solver = exu.MainSolverImplicitSecondOrder()
    settings = exu.SimulationSettings()
    settings.linearSolver.solverType = exu.LinearSolverType.EXUdense
    settings.solutionSettings.writeSolutionToFile = False
    solver.InitializeSolver(mbs, settings)
    solver.ComputeMassMatrix(mbs)
    M = np.array(solver.GetSystemMassMatrix())
    solver.ComputeODE2RHS(mbs)
    rhs = np.array(solver.GetSystemResidual())[: mbs.systemData.ODE2Size()]
    solver.FinalizeSolver(mbs, settings)
    return M, rhs


def _exudyn_frame(em: ExudynModel, name: str) -> np.ndarray:
    """World position (3,) of a named rfemb frame in the current configuration (a
    SensorKinematicTree evaluated directly)."""
    import exudyn as exu
    from exudyn.itemInterface import SensorKinematicTree

    link, local = em.frames[name]
    sensor = em.mbs.AddSensor(
        SensorKinematicTree(
            objectNumber=em.tree,
            linkNumber=link,
            localPosition=list(local),
            outputVariableType=exu.OutputVariableType.Position,
            writeToFile=False,
        )
    )
    em.mbs.Assemble()
    return np.asarray(em.mbs.GetSensorValues(sensor))


def check_exudyn(model: Model, *, count: int = 10, seed: int = 1) -> dict:
    """Largest relative errors against rfemb over `count` random states of Exudyn's mass
    matrix ("M"), of -RHS with the tree's P/D terms switched off (= bias F: gravity and
    Coriolis terms, "bias"), of the RHS with the model's springs and dampers as P/D terms
    (= Q - F, "rhs_with_springs") and of the named frames' positions ("frames")."""
    import dataclasses

    from rfemb.dynamics import frame_position

    bare = dataclasses.replace(model, stiffness=np.zeros(model.n), damping=np.zeros(model.n))
    err = {"M": 0.0, "bias": 0.0, "rhs_with_springs": 0.0, "frames": 0.0}
    for q, qd in _random_states(model, count, seed):
        M, F = mass_matrix_and_bias(model, q, qd)
        M_ex, rhs = _exudyn_mass_and_rhs(to_exudyn(bare, q0=q, qd0=qd), q, qd)
        err["M"] = max(err["M"], _relative(M_ex, M))
        err["bias"] = max(err["bias"], _relative(-rhs, F))
        em = to_exudyn(model, q0=q, qd0=qd)
        rhs = _exudyn_mass_and_rhs(em, q, qd)[1]
        err["rhs_with_springs"] = max(err["rhs_with_springs"], _relative(rhs, model.spring_damper_forces(q, qd) - F))
        for name in model.frames:
            err["frames"] = max(err["frames"], _relative(_exudyn_frame(em, name), frame_position(model, q, name)))
    return err


def simulate_exudyn(
    scenario,
    h: float,
    *,
    spectral_radius: float = 0.8,
    drive: str = "constraint",
    kp: float = 1e9,
    kv: float = 1e6,
    newton_tol: float = 1e-10,
    lead: float = 0.0,
) -> dict:
    """Run `scenario` in Exudyn with generalized-α (implicit, `spectral_radius`) at fixed
    step `h` (s); driven joints per `drive` (see :func:`to_exudyn`; with "pd" the reference
    is taken `lead`·h after the step's end).

    Returns dict: tip_range (m), wall_time (s, ``SolveDynamic`` only), cpu_time (s, process
    time of the same call: robust when the machine is shared), steps, h, success.
    """
    import exudyn as exu
    from exudyn.itemInterface import SensorKinematicTree

    system = PartitionedSystem(scenario.model, scenario.drives)

    def reference(t):
        motion = system.driven_motion(float(t))
        return motion[0], motion[1]

    q0, qd0 = initial_state(scenario)
    em = to_exudyn(
        scenario.model, system.driven, q0=q0, qd0=qd0, drive=drive, kp=kp, kv=kv, reference=reference, lead=lead * h
    )
    link, local = em.frames[scenario.tip_frame]
    sensor = em.mbs.AddSensor(
        SensorKinematicTree(
            objectNumber=em.tree,
            linkNumber=link,
            localPosition=list(local),
            outputVariableType=exu.OutputVariableType.Position,
            storeInternal=True,
            writeToFile=False,
        )
    )
    em.mbs.Assemble()
    steps = math.ceil(scenario.t_end / h - 1e-9)
    ss = exu.SimulationSettings()
    ti = ss.timeIntegration
    ti.numberOfSteps, ti.endTime, ti.verboseMode = steps, steps * h, 0
    ti.generalizedAlpha.spectralRadius = spectral_radius
    ti.newton.relativeTolerance, ti.newton.absoluteTolerance = newton_tol, 1e-12
    ss.solutionSettings.writeSolutionToFile = False
    ss.solutionSettings.sensorsWritePeriod = h
    ss.linearSolver.solverType = exu.LinearSolverType.EXUdense
    ss.displayStatistics = False
    start, cpu = time.perf_counter(), time.process_time()
    ok = em.mbs.SolveDynamic(ss, solverType=exu.DynamicSolverType.GeneralizedAlpha)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    data = em.mbs.GetSensorStoredData(sensor)
    return {
        "tip_range": residual_range(data[:, 0], data[:, 1 + scenario.vertical], scenario.window),
        "wall_time": wall,
        "cpu_time": cpu,
        "steps": steps,
        "h": h,
        "success": bool(ok),
    }


# --------------------------------------------------------------------------------------
# step search
# --------------------------------------------------------------------------------------
def largest_step_within(
    fn, reference: float, tol: float = 0.01, steps=(2e-3, 1e-3, 5e-4, 2.5e-4, 1e-4), *, confirm: bool = True
) -> dict:
    """Largest step of `steps` (tried from large to small) whose residual is within `tol`
    (relative) of `reference`.

    Args:
      fn: step (s) -> dict with at least "tip_range" (m; NaN or an exception = failure) and
        "wall_time" (s), e.g. ``lambda dt: simulate_mujoco(scenario, dt)``.
      reference: the converged residual tip range, m.
      confirm: also require the next smaller step of the list to be within `tol` (guards
        against a coarse step landing near the reference by chance).

    Returns dict: step (None if no step qualifies), tip_range, rel_error, wall_time of that
    step, and tried: every run as {step, tip_range, rel_error, wall_time, ok}.
    """
    tried = []
    for step in sorted(steps, reverse=True):
        try:
            out = fn(step)
            value, wall = float(out["tip_range"]), float(out["wall_time"])
        except Exception as err:  # a diverging or failing solver counts as outside
            value, wall = math.nan, math.nan
            print(f"  step {step:g}: failed ({type(err).__name__}: {err})")
        rel = value / reference - 1.0
        tried.append(
            {"step": step, "tip_range": value, "rel_error": rel, "wall_time": wall, "ok": bool(abs(rel) <= tol)}
        )
        ok = [t["ok"] for t in tried]
        if confirm and len(ok) >= 2 and ok[-1] and ok[-2]:
            return {**_found(tried[-2]), "tried": tried}
        if not confirm and ok[-1]:
            return {**_found(tried[-1]), "tried": tried}
    last = tried[-1] if tried and tried[-1]["ok"] else None
    return {**(_found(last) if last else {"step": None}), "tried": tried}


def _found(run: dict) -> dict:
    """The summary fields of one run of :func:`largest_step_within`."""
    return {
        "step": run["step"],
        "tip_range": run["tip_range"],
        "rel_error": run["rel_error"],
        "wall_time": run["wall_time"],
    }
