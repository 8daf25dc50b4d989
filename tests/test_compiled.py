"""The compiled (Numba) kernels agree with the NumPy reference formulation.

* `fast_mass_matrix_and_bias` (compiled Eqs. 1-6: the RNEA and CRBA recursions in
  `rfemb.dynamics._compiled`) equals `rfemb.dynamics.mass_matrix_and_bias` (the paper's
  Jacobian tables and subtree sums) on random branching trees — revolute and prismatic
  joints about random axes, massless connector bodies — of 1..30 bodies, and on both
  scenarios at random states; M is symmetric. (The Eq. 5 joint loads of the compiled path come
  from the hybrid pass's inverse dynamics: tests/test_articulated.py, tests/test_integrate_drift.py.)
* The compiled partitioned solve `rfemb.integrate._free_dynamics.free_accelerations` (what the
  modal integrators evaluate) gives the free accelerations of `PartitionedSystem.accelerations`
  (the Python path SciPy's integrators use).
* The compiled drive table (`drive_table`, `driven_motion` of the same module) reproduces
  `Braking` and `Locked` bit for bit in every phase, and exactly at the breakpoints on
  the side `piece` selects.

Error measure: ``rel(got, ref) = max|got - ref| / max|ref|`` over a whole array (as in
tests/test_dynamics.py). The two formulations are different algorithms (recursive passes
vs. table sums, spatial vectors about the base origin vs. lever arms from each joint), so
they agree to round-off only, not bitwise: measured worst 1.4e-14 for M and F over all the
trees below (1.4e-15 on the scenarios), hence the 1e-13 tolerance (7x margin; any modelling
difference, a wrong lever arm or a missing term, is >= 1e-3).

The kernel arrays are cached per model (`rfemb.dynamics._compiled.kernel_model`); the cache must
neither hand a new model the arrays of a dead one nor keep models alive
(`test_kernel_cache_follows_the_model`).
"""

from __future__ import annotations

import dataclasses
import weakref

import numpy as np
import pytest

from conftest import random_tree  # tests/ is on sys.path under pytest
from rfemb import ModelError
from rfemb.dynamics import PartitionedSystem, fast_mass_matrix_and_bias, mass_matrix_and_bias
from rfemb.dynamics._compiled import KernelArrays, kernel_model
from rfemb.integrate._errors import ModalUnsupported
from rfemb.integrate._free_dynamics import (
    drive_table,
    driven_motion,
    free_accelerations,
    free_problem,
    make_stage_workspace,
)
from rfemb.model import Braking, Locked, Prescribed, braking_profile

# Compiled kernel vs NumPy reference: round-off only (measured worst 1.4e-14).
KERNEL_RTOL = 1e-13
# Partitioned solve, Python (NumPy LU) vs compiled (Cholesky): the same M and F up to ~1e-15, then
# two different backward-stable solves with M_ff, whose condition number is 6.3e4
# (planar) / 2.6e4 (spatial): their forward difference is bounded by ~cond·ε ≈ 1e-11. At
# random states (q_f ~ 1e-2 rad, q'_f ~ 1 rad/s, little cancellation in the right-hand
# side) it is measured 4.1e-13 (planar) / 3.3e-13 (spatial) for the samples below, under
# the 1e-12 asked for (200 other random samples: worst 7.9e-13).
PARTITION_RTOL = 1e-12
# Near equilibrium (states of an actual simulation) q''_f is a small difference of large
# spring, gravity and inertial forces (~k·q_f), so a forward comparison measures that
# cancellation (measured up to 2.2e-11 relative), not the solve. The meaningful check is
# backward: the compiled q''_f satisfies the Python equations M_ff q''_f = Q_f - F_f -
# M_fd q''_d to round-off of the terms' magnitudes: measured 7e-15 to 1.4e-14 of that scale on
# the simulated spatial states (21 coordinates; the spread follows round-off-level changes of
# the trajectory, e.g. of the initial equilibrium at 1e-17 relative), 2.5e-15 on the planar ones.
BACKWARD_RTOL = 3e-14

SIZES = (1, 2, 3, 4, 6, 9, 13, 20, 30)
SEEDS = (0, 1, 2, 3, 4, 5)


def rel(got, ref) -> float:
    """max |got - ref| / max |ref|; an identically zero reference is judged absolutely."""
    got, ref = np.asarray(got, dtype=float), np.asarray(ref, dtype=float)
    scale = np.abs(ref).max() if ref.size else 0.0
    return float(np.abs(got - ref).max() / (scale if scale > 0.0 else 1.0)) if ref.size else 0.0


def assert_rel(got, ref, tol, what):
    err = rel(got, ref)
    assert err <= tol, f"{what}: relative error {err:.3e} > {tol:.1e}"


def check_kernel(model, q, qd, what):
    M, F = fast_mass_matrix_and_bias(model, q, qd)
    M_ref, F_ref = mass_matrix_and_bias(model, q, qd)
    assert M.shape == (model.n, model.n) and F.shape == (model.n,)
    assert np.isfinite(M).all() and np.isfinite(F).all()
    assert_rel(M, M_ref, KERNEL_RTOL, f"{what}: M")
    assert_rel(F, F_ref, KERNEL_RTOL, f"{what}: F")
    # the kernel symmetrises explicitly: M is symmetric bit for bit
    assert np.array_equal(M, M.T), f"{what}: M not symmetric"
    # and positive definite (a mass matrix); Cholesky raises otherwise
    np.linalg.cholesky(M)
    return M, F


def diagonal_inertias(model):
    """The model with each body's inertia reduced to its diagonal (still positive definite)."""
    return dataclasses.replace(model, inertia=model.inertia * np.eye(3))


def scenario_state(scenario, rng):
    """Random state: robot joints O(1) rad and rad/s, beam SDEs O(1e-2) rad, O(1) rad/s."""
    n = scenario.model.n
    robot = np.zeros(n, dtype=bool)
    robot[list(scenario.drives)] = True
    return rng.normal(size=n) * np.where(robot, 1.0, 1e-2), rng.normal(size=n)


# --------------------------------------------------------------------------------------
# 1. M and F: compiled kernel vs NumPy reference
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("seed", SEEDS)
def test_kernel_matches_reference_random_trees(seed, n):
    rng = np.random.default_rng(7919 * seed + n)
    # default mix (30 % prismatic, 15 % massless connectors), a prismatic-heavy tree, a
    # connector-heavy one and one of inertias diagonal in the body frames (the kernel's cheaper
    # rotation of those); all kept alive for the whole test (distinct ids in the cache)
    models = [
        random_tree(rng, n),
        random_tree(rng, n, prismatic=0.8, massless=0.1),
        random_tree(rng, n, prismatic=0.2, massless=0.6),
        diagonal_inertias(random_tree(rng, n)),
    ]
    for k, model in enumerate(models):
        for _ in range(3):
            # O(1) rad and m: large rotations, long slides, fast velocities
            q, qd = rng.normal(size=n) * 1.5, rng.normal(size=n) * 2.0
            check_kernel(model, q, qd, f"tree seed={seed} n={n} variant={k}")


def test_random_trees_cover_every_joint_and_body_kind():
    # the trees above really contain what the kernel must handle: prismatic joints,
    # massless connectors, branching (a body with two successors), several roots
    rng = np.random.default_rng(3)
    models = [random_tree(rng, 20, prismatic=p, massless=m) for p, m in ((0.3, 0.15), (0.8, 0.1), (0.2, 0.6))]
    prismatic = sum(int((~m.is_revolute).sum()) for m in models)
    massless = sum(int((m.mass == 0.0).sum()) for m in models)
    branching = [np.bincount(m.parent[m.parent >= 0], minlength=m.n).max() for m in models]
    roots = [int((m.parent < 0).sum()) for m in models]
    assert prismatic >= 10 and massless >= 5 and min(branching) >= 2 and max(roots) >= 2
    for k, model in enumerate(models):
        check_kernel(model, rng.normal(size=20), rng.normal(size=20), f"coverage tree {k}")


def test_kernel_at_rest_without_gravity_has_zero_bias():
    # q' = 0 and g = 0: F must vanish identically (no velocity terms, no weight)
    rng = np.random.default_rng(11)
    model = random_tree(rng, 9, gravity=(0.0, 0.0, 0.0))
    M, F = check_kernel(model, rng.normal(size=9), np.zeros(9), "resting tree")
    assert np.abs(F).max() <= 1e-14 * max(1.0, np.abs(M).max())  # round-off of 0 only


def test_kernel_matches_reference_scenarios(planar_scenario, spatial_scenario):
    rng = np.random.default_rng(20261213)
    for scenario in (planar_scenario, spatial_scenario):
        n = scenario.model.n
        for _ in range(5):
            check_kernel(scenario.model, *scenario_state(scenario, rng), scenario.name)
        # fully random state (large beam deflections): still an exact identity
        check_kernel(scenario.model, rng.normal(size=n), rng.normal(size=n), f"{scenario.name}, random state")


def test_kernel_cache_follows_the_model():
    # Create, evaluate and drop models of equal size one after the other, as any loop
    # over models does. CPython reuses freed addresses (ids repeated for ~9 of these 30
    # models), so a cache keyed by id(model) would return a dead model's arrays, O(1)
    # wrong; the cache must be keyed by the model itself and not keep it alive.
    worst, reused, seen = 0.0, 0, set()
    for seed in range(30):
        rng = np.random.default_rng(seed)
        model = random_tree(rng, 4)
        reused += id(model) in seen
        seen.add(id(model))
        q, qd = rng.normal(size=4), rng.normal(size=4)
        M, F = fast_mass_matrix_and_bias(model, q, qd)
        M_ref, F_ref = mass_matrix_and_bias(model, q, qd)
        worst = max(worst, rel(M, M_ref), rel(F, F_ref))
        alive = weakref.ref(model)
        del model  # freed at once by reference counting, unless the cache holds it
        assert alive() is None, "the kernel cache keeps the model alive"
    assert worst <= KERNEL_RTOL, f"stale kernel arrays: relative error {worst:.3g} ({reused} reused ids)"


def test_kernel_model_arrays_are_the_models():
    # the kernel layout: C-contiguous int64 joint rows and one float64 row per body (the base's: gravity);
    # the rows repeat the tree (parent, kind) as floats, which the passes read, with the kind of inertia
    # (0 none, 1 diagonal, 2 full) and the first body of each one's run of direct predecessors
    model = random_tree(np.random.default_rng(5), 7)
    model = dataclasses.replace(
        model, inertia=np.where(np.arange(7)[:, None, None] % 2, model.inertia * np.eye(3), model.inertia)
    )
    parents = list(model.parent)
    runs = [0] * 7
    for i in range(7):
        runs[i] = runs[i - 1] if i and parents[i] == i - 1 else i
    km = kernel_model(model)
    assert isinstance(km.arrays(), KernelArrays)
    parent, revolute, body = km.arrays()
    assert parent.dtype == revolute.dtype == np.int64 and body.dtype == np.float64
    assert all(a.flags.c_contiguous for a in km.arrays()) and body.shape == (8, 23)
    np.testing.assert_array_equal(parent, model.parent)
    np.testing.assert_array_equal(revolute, model.is_revolute)
    for got, ref in (
        (body[:7, 0:3], model.axis),
        (body[:7, 3:6], model.origin),
        (body[:7, 6:9], model.com),
        (body[:7, 9], model.mass),
        (body[:7, 10:19], model.inertia.reshape(7, 9)),
        (body[:7, 19], model.parent),
        (body[:7, 20], model.is_revolute),
        (body[:7, 21], np.where(model.mass == 0.0, 0, np.where(np.arange(7) % 2, 1, 2))),
        (body[:7, 22], runs),
        (body[7, :3], model.gravity),
        (body[7, 3:], np.zeros(20)),
        (km.stiffness, model.stiffness),
        (km.damping, model.damping),
        (km.rest, model.rest),
    ):
        np.testing.assert_array_equal(got, ref)
    assert kernel_model(model) is km  # cached while the model lives


# --------------------------------------------------------------------------------------
# 2. Partitioned free accelerations: Python path vs compiled solve
# --------------------------------------------------------------------------------------


def _compiled_free_accelerations(system, t, piece, q_f, qd_f):
    """free_accelerations at (t, piece, q_f, q'_f): (q''_f, copy of M_ff)."""
    problem = free_problem(system)
    out = np.empty(system.free.size)
    Mff = free_accelerations(
        problem,
        float(t),
        float(piece),
        np.ascontiguousarray(q_f, dtype=float),
        np.ascontiguousarray(qd_f, dtype=float),
        out,
        make_stage_workspace(problem),
    )
    return out, np.array(Mff)  # M_ff is an array of the scratch workspace


def _backward_error(system, t, piece, q_f, qd_f, acc, Mff):
    """max|M_ff q''_f - (Q_f - F_f - M_fd q''_d)| over the magnitude of those terms, with
    everything but q''_f from the Python path (drives, spring-dampers, reference M and F)."""
    f, d = system.free, system.driven
    q, qd, qdd_d = system.full_state(t, q_f, qd_f, piece)
    M, F = mass_matrix_and_bias(system.model, q, qd)
    terms = (system.model.spring_damper_forces(q, qd)[f], -F[f], -M[np.ix_(f, d)] @ qdd_d)
    scale = sum(np.abs(x) for x in terms) + np.abs(M[np.ix_(f, f)]) @ np.abs(acc)
    return float(np.abs(M[np.ix_(f, f)] @ acc - sum(terms)).max() / scale.max())


@pytest.mark.parametrize("name", ["planar", "spatial"])
def test_free_accelerations_match_partitioned_system(name, planar_scenario, spatial_scenario):
    scenario = {"planar": planar_scenario, "spatial": spatial_scenario}[name]
    system = PartitionedSystem(scenario.model, scenario.drives)
    f = system.free
    nf = f.size
    rng = np.random.default_rng(17)
    t_bo, t_bf = scenario.t_brake, scenario.t_stop
    # random times in phases A, B and C, plus both sides of both breakpoints
    times = [(t, t) for t in rng.uniform(0.0, scenario.t_end, 25)]
    times += [(t_bo, t_bo - 1e-3), (t_bo, t_bo + 1e-3), (t_bf, t_bf - 1e-3), (t_bf, t_bf + 1e-3), (0.0, 0.0)]
    # states along an actual simulation as well (near equilibrium, see BACKWARD_RTOL)
    trajectory = scenario.simulate()
    phases = set()
    for t, piece in times:
        phases.add(int(piece >= t_bo) + int(piece >= t_bf))
        # random: beam deflections ~1e-2 rad and rates ~1 rad/s
        q_f, qd_f = rng.normal(size=nf) * 1e-2, rng.normal(size=nf)
        acc, Mff = _compiled_free_accelerations(system, t, piece, q_f, qd_f)
        q, qd, qdd, _ = system.accelerations(t, q_f, qd_f, piece)
        where = f"{name}: t={t:.6g} piece={piece:.6g}"
        assert_rel(acc, qdd[f], PARTITION_RTOL, f"{where}: q''_f")
        M, _ = fast_mass_matrix_and_bias(scenario.model, q, qd)
        assert_rel(Mff, M[np.ix_(f, f)], KERNEL_RTOL, f"{where}: M_ff")
        assert _backward_error(system, t, piece, q_f, qd_f, acc, Mff) <= BACKWARD_RTOL, where
        # simulated state at t
        y = trajectory.free_state([t])[0]
        acc, Mff = _compiled_free_accelerations(system, t, piece, y[:nf], y[nf:])
        err = _backward_error(system, t, piece, y[:nf], y[nf:], acc, Mff)
        assert err <= BACKWARD_RTOL, f"{where}, simulated state: backward error {err:.3g}"
    assert phases == {0, 1, 2}
    # the robot's motion matters here: the free accelerations at a braking time differ
    # from those with the robot at rest by far more than the tolerance (non-vacuous)
    q_f, qd_f = np.zeros(nf), np.zeros(nf)  # undeflected, at rest: only gravity and the robot act
    moving, _ = _compiled_free_accelerations(system, 0.5 * (t_bo + t_bf), 0.5 * (t_bo + t_bf), q_f, qd_f)
    resting, _ = _compiled_free_accelerations(system, scenario.t_end, scenario.t_end, q_f, qd_f)
    assert rel(moving, resting) > 1e-2


# --------------------------------------------------------------------------------------
# 3. Compiled drive table vs the Python drives
# --------------------------------------------------------------------------------------


def _drives_under_test():
    """The planar profile (with start offsets), a Braking from t = 0, a negative speed, Locked."""
    drives = braking_profile((np.pi / 4, np.pi / 4, np.pi / 2), 0.509, equivalent_time=1.0, starts=(0.3, -1.2, 2.0))
    return drives + [Braking(-1.3, 0.0, 0.4, 0.1), Braking(2.5, 0.25, 1.5), Locked(0.7), Locked(-0.25)]


def _compiled(table, t, piece):
    k = table.shape[0]
    q, qd, qdd = np.empty(k), np.empty(k), np.empty(k)
    driven_motion(table, float(t), float(piece), q, qd, qdd)
    return q, qd, qdd


def _python(drives, t, piece):
    return tuple(np.array(v) for v in zip(*(d(t, piece) for d in drives)))


def _assert_drives_equal(drives, table, t, piece):
    """q, q', q'' of the compiled table and of the Python drives, bit for bit."""
    q, qd, qdd = _compiled(table, t, piece)
    q_ref, qd_ref, qdd_ref = _python(drives, t, piece)
    where = f"t={t!r} piece={piece!r}"
    np.testing.assert_array_equal(q, q_ref, err_msg=f"q at {where}")
    np.testing.assert_array_equal(qd, qd_ref, err_msg=f"q' at {where}")
    np.testing.assert_array_equal(qdd, qdd_ref, err_msg=f"q'' at {where}")
    return q, qd, qdd


def test_empty_drive_table_and_unsupported_drive():
    """The layout itself is tested in test_drives.py (every drive a piecewise polynomial)."""
    assert drive_table([]).shape == (0, 1, 2)
    with pytest.raises(ModalUnsupported, match="Prescribed"):
        drive_table([Locked(0.0), Prescribed(lambda t: (t, 1.0, 0.0))])


def test_drive_table_reproduces_drives_in_every_phase():
    drives = _drives_under_test()
    table = drive_table(drives)
    rng = np.random.default_rng(23)
    bounds = sorted({b for d in drives for b in d.breakpoints} | {0.0, 3.0})
    count = 0
    for lo, hi in zip(bounds[:-1], bounds[1:]):  # every smooth piece of every drive
        for t in rng.uniform(lo, hi, 150):
            # piece = t (the Python default picks the piece containing t) and piece=None
            _assert_drives_equal(drives, table, t, t)
            q, qd, qdd = _compiled(table, t, t)
            np.testing.assert_array_equal(qdd, _python(drives, t, None)[2])
            count += 1
    assert count == 150 * (len(bounds) - 1)
    # beyond the simulated spans too: negative times stay in phase A, late ones in C
    for t in (-0.5, 10.0, 1e3):
        _assert_drives_equal(drives, table, t, t)


def test_drive_table_at_breakpoints_follows_piece():
    drives = _drives_under_test()
    table = drive_table(drives)
    for j, d in enumerate(drives):
        if not isinstance(d, Braking):
            continue
        w, t_bo, t_bf = d.speed, d.t_brake, d.t_stop
        # exactly at t_bo: piece before -> phase A (q'' = 0, q' = w); piece after -> phase B
        if t_bo > 0.0:
            q_a, qd_a, qdd_a = _assert_drives_equal(drives, table, t_bo, 0.5 * t_bo)
            assert (qd_a[j], qdd_a[j]) == (w, 0.0)
        q_b, qd_b, qdd_b = _assert_drives_equal(drives, table, t_bo, 0.5 * (t_bo + t_bf))
        assert (qd_b[j], qdd_b[j]) == (w, -w / d.duration)
        # the default piece (None: the one starting at t) is phase B at t_bo as well
        assert _python(drives, t_bo, None)[2][j] == -w / d.duration
        if t_bo > 0.0:  # q is continuous across t_bo: both sides give s + w t_bo here
            assert q_a[j] == q_b[j] == d.start + w * t_bo
        # exactly at t_bf: piece before -> end of phase B; piece after -> phase C (stopped)
        q_b, qd_b, qdd_b = _assert_drives_equal(drives, table, t_bf, 0.5 * (t_bo + t_bf))
        assert qdd_b[j] == -w / d.duration and abs(qd_b[j]) <= 4 * np.spacing(abs(w))  # w(1 - τ/Δt), τ ≈ Δt
        q_c, qd_c, qdd_c = _assert_drives_equal(drives, table, t_bf, t_bf + 1.0)
        assert (qd_c[j], qdd_c[j]) == (0.0, 0.0) and q_c[j] == d.start + w * (t_bo + 0.5 * d.duration)
        # and q is continuous across t_bf to round-off of its scale
        assert abs(q_b[j] - q_c[j]) <= 4 * np.spacing(abs(d.start) + abs(w) * t_bf)


def test_drive_table_phase_b_position_is_bit_identical():
    drives = braking_profile((np.pi / 4, np.pi / 4, np.pi / 2), 0.509, equivalent_time=1.0, starts=(0.3, -1.2, 2.0))
    table = drive_table(drives)
    t_bo, t_bf = drives[0].t_brake, drives[0].t_stop
    mismatches = 0
    for t in np.random.default_rng(29).uniform(t_bo, t_bf, 2000):
        mismatches += int((_compiled(table, t, t)[0] != _python(drives, t, t)[0]).sum())
    # the same formula in the same operation order (0.5·w·τ·τ/Δt): not even the last bit
    # may differ (a different order, e.g. τ**2, differs at ~1-5 % of the times)
    assert mismatches == 0, f"{mismatches} positions differ in the last bit"


def test_partitioned_system_uses_the_same_drive_motion(planar_scenario):
    # the Python driven motion the SciPy path uses and the compiled table agree at the
    # times the integrators evaluate (piece midpoints), for the scenario's own drives
    system = PartitionedSystem(planar_scenario.model, planar_scenario.drives)
    table = drive_table(system.drives)
    for a, b in (
        (0.0, planar_scenario.t_brake),
        (planar_scenario.t_brake, planar_scenario.t_stop),
        (planar_scenario.t_stop, planar_scenario.t_end),
    ):
        piece = 0.5 * (a + b)
        for t in np.linspace(a, b, 41):
            q, qd, qdd = _compiled(table, t, piece)
            ref = system.driven_motion(t, piece)
            np.testing.assert_array_equal(qd, ref[1])
            np.testing.assert_array_equal(qdd, ref[2])
            np.testing.assert_array_equal(q, ref[0])


def test_fast_call_converts_other_vectors_and_refuses_wrong_shapes():
    # float64 C-contiguous vectors go straight to the compiled kernel; lists, integers and strided views are
    # converted once (the same numbers: bit for bit the same M, F); a wrong length or a matrix is a ModelError
    model = random_tree(np.random.default_rng(2), 5)
    q, qd = np.arange(5.0) * 0.3, np.ones(5)
    M, F = fast_mass_matrix_and_bias(model, q, qd)
    wide = np.zeros((5, 2))
    wide[:, 0] = q
    for q_in, qd_in in ((list(q), list(qd)), (q, np.ones(5, dtype=np.int64)), (wide[:, 0], qd)):
        M2, F2 = fast_mass_matrix_and_bias(model, q_in, qd_in)
        assert np.array_equal(M2, M) and np.array_equal(F2, F)
    for q_in, qd_in in ((q[:4], qd), (q, np.ones(6)), (wide, qd), (q, ["a"] * 5)):
        with pytest.raises(ModelError, match="fast_mass_matrix_and_bias: .*q"):
            fast_mass_matrix_and_bias(model, q_in, qd_in)


def test_fast_call_fills_given_outputs():
    # out=(M, F): the same arrays back, filled with the values of a fresh call (bit for bit); outputs of another
    # size, dtype or layout are a ModelError
    model = random_tree(np.random.default_rng(4), 6)
    q, qd = np.linspace(-1.0, 1.0, 6), np.ones(6)
    out = (np.full((6, 6), np.nan), np.full(6, np.nan))
    got = fast_mass_matrix_and_bias(model, q, qd, out=out)
    assert got[0] is out[0] and got[1] is out[1]
    M, F = fast_mass_matrix_and_bias(model, q, qd)
    assert np.array_equal(out[0], M) and np.array_equal(out[1], F)
    for bad in (
        (np.empty((5, 5)), np.empty(5)),
        (np.empty((6, 6)), np.empty(5)),
        (np.empty((6, 6), dtype=np.float32), np.empty(6)),
        (np.empty((6, 12))[:, ::2], np.empty(6)),
    ):
        with pytest.raises(ModelError, match="fast_mass_matrix_and_bias"):
            fast_mass_matrix_and_bias(model, q, qd, out=bad)
