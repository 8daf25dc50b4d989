"""Dynamics of the tree model (paper Eqs. 1-6) checked against independent references.

* Pinocchio (CRBA, RNEA with and without external forces, joint reactions data.f) for
  M(q), F(q, q'), Q and the full joint loads of Eq. 5, on random trees and both scenarios.
* Internal consistency: columns of M from inverse dynamics, symmetry of the raw
  kinetostatic projection, positive definiteness, Eq. 6 as the projection of Eq. 5.
* Kinematics (Eqs. 1-3) by central finite differences along smooth paths q(t).
* Hand-computed single-body cases (pendulum, slider) for the joint loads.
* Energy: kinetic energy = q'^T M q' / 2, gravity potential gradient = F(q, 0), and the
  power balance dE/dt = q' . Q.

Error measure everywhere: ``rel(got, ref) = max|got - ref| / max|ref|`` (one scale for a
whole array, so small entries are judged against the array's magnitude). Double precision
round-off of these O(n)-deep sums is ~1e-15 relative (measured worst: 4e-15); the
Pinocchio tolerances of 1e-10 leave five orders of margin while still catching any
modelling error (a wrong lever arm or a missing term shows up at >= 1e-3).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin  # a declared test dependency (PyPI `pin`): fail loudly, never skip
import pytest

import rfemb
from conftest import random_tree  # tests/ is on sys.path under pytest
from rfemb.dynamics import (
    interaction_tables,
    inverse_dynamics,
    joint_loads,
    kinematics,
    mass_matrix_and_bias,
    mechanical_energy,
)
from rfemb.io import to_pinocchio

SIZES = (1, 2, 5, 12, 25)
SEEDS = (0, 1, 2, 3, 4)
TREE_CASES = [(seed, n) for seed in SEEDS for n in SIZES]

# Against Pinocchio: independent algorithm (spatial-vector recursions vs. Jacobian tables
# and subtree sums); round-off is ~1e-15, a modelling error would be >= 1e-3.
PIN_RTOL = 1e-10
# Same-library identities that differ only by a few extra floating-point operations.
SELF_RTOL = 1e-12


def rel(got, ref, scale=None) -> float:
    """max |got - ref| / max |ref| (relative error on the array's own scale), or on a
    given natural `scale` when the reference itself may vanish."""
    got, ref = np.asarray(got, dtype=float), np.asarray(ref, dtype=float)
    scale = np.abs(ref).max() if scale is None else scale
    # an identically zero reference (e.g. omega of an all-prismatic tree) is judged in
    # absolute terms, with the same tolerance
    return float(np.abs(got - ref).max() / (scale if scale > 0.0 else 1.0))


def assert_rel(got, ref, tol, what, scale=None):
    err = rel(got, ref, scale)
    assert err <= tol, f"{what}: relative error {err:.3e} > {tol:.1e}"


def tree(seed, n, **kw):
    rng = np.random.default_rng(1000 * seed + n)
    return random_tree(rng, n, **kw), rng


def random_state(rng, n):
    return rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)


def scenario_state(scenario, rng):
    """q of order 1 rad for the driven robot joints, 1e-2 rad for the beam's SDEs."""
    n = scenario.model.n
    robot = np.zeros(n, dtype=bool)
    robot[list(scenario.drives)] = True
    scale = np.where(robot, 1.0, 1e-2)
    return rng.normal(size=n) * scale, rng.normal(size=n) * scale, rng.normal(size=n) * scale


def pin_setup(model):
    pm, order = to_pinocchio(model)
    return pm, pm.createData(), order


def pin_mass_matrix(pm, data, qp):
    Mp = pin.crba(pm, data, qp)
    return np.triu(Mp) + np.triu(Mp, 1).T  # Pinocchio fills the upper triangle only


def pin_fext(pm, data, qp, order, com, f_world, t_world):
    """World force f at world COM point c plus torque t -> pin.Force per joint, local frame,
    about the joint origin: (R^T f, R^T((c - p) x f + t)) with oMi = (R, p)."""
    pin.forwardKinematics(pm, data, qp)
    fext = [pin.Force.Zero()]  # joint 0 is the universe
    for k, i in enumerate(order):
        M = data.oMi[k + 1]
        R, p = M.rotation, M.translation
        fext.append(pin.Force(R.T @ f_world[i], R.T @ (np.cross(com[i] - p, f_world[i]) + t_world[i])))
    return fext


@pytest.fixture(params=["planar", "spatial"])
def scenario(request, planar_scenario, spatial_scenario):
    return {"planar": planar_scenario, "spatial": spatial_scenario}[request.param]


# --------------------------------------------------------------------------------------
# 1. M and F against Pinocchio (CRBA, RNEA), with and without external loads
# --------------------------------------------------------------------------------------


def _check_against_pinocchio(model, q, qd, qdd, what):
    pm, data, order = pin_setup(model)
    qp, vp, ap = q[order], qd[order], qdd[order]
    M, F = mass_matrix_and_bias(model, q, qd)
    assert_rel(M[np.ix_(order, order)], pin_mass_matrix(pm, data, qp), PIN_RTOL, f"{what}: M vs CRBA")
    # RNEA with a = 0 is Coriolis/centrifugal + gravity, exactly rfemb's F
    assert_rel(F[order], pin.rnea(pm, data, qp, vp, np.zeros(model.n)), PIN_RTOL, f"{what}: F vs RNEA(a=0)")
    Q = inverse_dynamics(model, q, qd, qdd)
    assert_rel(Q[order], pin.rnea(pm, data, qp, vp, ap), PIN_RTOL, f"{what}: Q vs RNEA")


@pytest.mark.parametrize("seed,n", TREE_CASES)
def test_mass_matrix_and_bias_match_pinocchio_random_trees(seed, n):
    model, rng = tree(seed, n)
    for _ in range(3):
        _check_against_pinocchio(model, *random_state(rng, n), f"tree seed={seed} n={n}")


@pytest.mark.parametrize("seed", SEEDS)
def test_prismatic_heavy_trees_match_pinocchio(seed):
    # many prismatic joints exercise the slide terms (a^k, 2 p' omega x a) of Eq. 2-3
    model, rng = tree(seed, 12, prismatic=0.7, massless=0.3)
    _check_against_pinocchio(model, *random_state(rng, 12), f"prismatic tree seed={seed}")


def test_scenarios_match_pinocchio(scenario):
    rng = np.random.default_rng(7)
    for _ in range(3):
        _check_against_pinocchio(scenario.model, *scenario_state(scenario, rng), scenario.name)
    # and a fully random state (large beam deflections), still an exact identity
    n = scenario.model.n
    _check_against_pinocchio(scenario.model, *random_state(rng, n), f"{scenario.name}, random state")


def _check_external(model, q, qd, qdd, f_ext, t_ext, what):
    pm, data, order = pin_setup(model)
    qp, vp, ap = q[order], qd[order], qdd[order]
    com = kinematics(model, q, qd).com
    fext = pin_fext(pm, data, qp, order, com, f_ext, t_ext)
    _, F = mass_matrix_and_bias(model, q, qd, f_ext=f_ext, t_ext=t_ext)
    assert_rel(F[order], pin.rnea(pm, data, qp, vp, np.zeros(model.n), fext), PIN_RTOL, f"{what}: F with f_ext")
    Q = inverse_dynamics(model, q, qd, qdd, f_ext=f_ext, t_ext=t_ext)
    assert_rel(Q[order], pin.rnea(pm, data, qp, vp, ap, fext), PIN_RTOL, f"{what}: Q with f_ext")
    # the external loads must actually matter (else the check above would be vacuous)
    _, F0 = mass_matrix_and_bias(model, q, qd)
    assert rel(F, F0) > 1e-3


@pytest.mark.parametrize("seed,n", TREE_CASES)
def test_external_loads_match_pinocchio(seed, n):
    model, rng = tree(seed, n)
    q, qd, qdd = random_state(rng, n)
    f_ext, t_ext = rng.normal(size=(n, 3)) * 3.0, rng.normal(size=(n, 3))
    _check_external(model, q, qd, qdd, f_ext, t_ext, f"tree seed={seed} n={n}")


def test_external_loads_match_pinocchio_scenarios(scenario):
    rng = np.random.default_rng(11)
    model = scenario.model
    q, qd, qdd = scenario_state(scenario, rng)
    massive = model.mass[:, None] > 0  # loads on real bodies, none on connectors
    f_ext = np.where(massive, rng.normal(size=(model.n, 3)), 0.0)
    t_ext = np.where(massive, rng.normal(size=(model.n, 3)) * 0.1, 0.0)
    _check_external(model, q, qd, qdd, f_ext, t_ext, scenario.name)


# --------------------------------------------------------------------------------------
# 2. Columns of M from inverse dynamics; 3. symmetry and positive definiteness
# --------------------------------------------------------------------------------------


def _check_columns(model, q, what):
    n = model.n
    zero = np.zeros(n)
    M, _ = mass_matrix_and_bias(model, q, zero)
    base = inverse_dynamics(model, q, zero, zero)
    cols = np.column_stack([inverse_dynamics(model, q, zero, e) - base for e in np.eye(n)])
    # ID(e_i) - ID(0) = M e_i + F - F: only the cancellation of F (|F| <= ~10 |M| here)
    # adds round-off, ~1e-15 of max|M|; 1e-12 leaves a 1000x margin.
    assert_rel(cols, M, SELF_RTOL, f"{what}: columns of M from inverse dynamics")


@pytest.mark.parametrize("seed,n", TREE_CASES)
def test_mass_matrix_columns_from_inverse_dynamics(seed, n):
    model, rng = tree(seed, n)
    _check_columns(model, rng.normal(size=n), f"tree seed={seed} n={n}")


def test_mass_matrix_columns_from_inverse_dynamics_scenarios(scenario):
    q, _, _ = scenario_state(scenario, np.random.default_rng(3))
    _check_columns(scenario.model, q, scenario.name)


def _raw_mass_matrix(model, q):
    """Eq. 6 projection of the C tables, *before* rfemb symmetrises it."""
    kin = kinematics(model, q, np.zeros(model.n))
    tab = interaction_tables(model, kin)
    return np.einsum("ia,ian->in", kin.a, tab.C1) + np.einsum("ia,ian->in", kin.e, tab.C2)


@pytest.mark.parametrize("seed,n", TREE_CASES)
def test_raw_projection_is_symmetric(seed, n):
    # M_ij = a_i.C1_ij + e_i.C2_ij is symmetric by the kinetostatic derivation, not by
    # construction; asymmetry would betray an inconsistent lever arm. Round-off ~1e-16.
    model, rng = tree(seed, n)
    Mr = _raw_mass_matrix(model, rng.normal(size=n))
    assert_rel(Mr.T, Mr, 1e-13, "raw M symmetry")


def test_scenario_mass_matrix_symmetric_positive_definite(scenario):
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, qd, _ = scenario_state(scenario, rng)
        Mr = _raw_mass_matrix(scenario.model, q)
        assert_rel(Mr.T, Mr, 1e-13, f"{scenario.name}: raw M symmetry")
        M, _ = mass_matrix_and_bias(scenario.model, q, qd)
        eig = np.linalg.eigvalsh(M)
        # entries carry round-off ~1e-16 max|M|; a smallest eigenvalue above 1e-12 of the
        # largest is positive for real, not by noise (measured ratios ~1e-5..1e-4)
        assert eig.min() > 1e-12 * eig.max(), f"{scenario.name}: eigenvalues {eig.min():.3e}..{eig.max():.3e}"
        np.linalg.cholesky(M)  # raises if not positive definite


@pytest.mark.parametrize("seed,n", TREE_CASES)
def test_random_tree_mass_matrix_positive_definite(seed, n):
    model, rng = tree(seed, n)
    eig = np.linalg.eigvalsh(mass_matrix_and_bias(model, rng.normal(size=n), np.zeros(n))[0])
    assert eig.min() > 1e-12 * eig.max(), f"eigenvalues {eig.min():.3e}..{eig.max():.3e}"


# --------------------------------------------------------------------------------------
# 4. Kinematics by finite differences (Eqs. 1-3)
# --------------------------------------------------------------------------------------

# Fourth-order central differences, f'(0) ~ [f(-2H) - 8 f(-H) + 8 f(H) - f(2H)] / (12 H):
# truncation H^4 |f^(5)| / 30 ~ 1e-15 relative, round-off ~ eps |f| / H ~ 1e-12 relative for
# these O(1) trees (measured worst over all cases below: 6e-12). FD_RTOL = 1e-10 keeps a
# ~15x margin; a wrong Jacobian column or remainder term gives errors >= 1e-3. (A plain
# two-point difference would need ~1e-8: its best error is eps^(2/3) ~ 1e-10..1e-9.)
H = 5e-4
FD_RTOL = 1e-10


def d_dt(fun, h=H):
    """d/dt fun(t) at t = 0, fourth-order central difference (fun returns arrays)."""
    return (fun(-2 * h) - 8 * fun(-h) + 8 * fun(h) - fun(2 * h)) / (12 * h)


def _vee(W):
    """Axial vectors of (n, 3, 3) (near-)skew matrices."""
    return 0.5 * np.stack([W[:, 2, 1] - W[:, 1, 2], W[:, 0, 2] - W[:, 2, 0], W[:, 1, 0] - W[:, 0, 1]], axis=-1)


@pytest.mark.parametrize("prismatic", [0.3, 0.7])
@pytest.mark.parametrize("seed,n", TREE_CASES)
def test_velocities_are_derivatives_of_positions(seed, n, prismatic):
    model, rng = tree(seed, n, prismatic=prismatic)
    q, qd, _ = random_state(rng, n)
    k0 = kinematics(model, q, qd)

    def kin(t):  # along q(t) = q + t q'
        return kinematics(model, q + t * qd, qd)

    # Eq. 3a: x'^i = A1 q' is d/dt x^i (the fields are the same product: exact)
    assert_rel(k0.A1 @ qd, k0.com_velocity, 1e-14, "com_velocity = A1 q'")
    assert_rel(d_dt(lambda t: kin(t).com), k0.com_velocity, FD_RTOL, "com velocity vs FD of com")
    # Eq. 2a/3b: skew(omega^i) = T'^i T^iT
    assert_rel(k0.A2 @ qd, k0.omega, 1e-14, "omega = A2 q'")
    Tdot = d_dt(lambda t: kin(t).T)
    assert_rel(_vee(Tdot @ k0.T.transpose(0, 2, 1)), k0.omega, FD_RTOL, "omega vs FD of T")
    # joint points and origins: differentiate too (they feed the lever arms of Eq. 5);
    # v(origin^i) = A1-like sum over the chain: sum_k q'_k (a^k + e^k x (o^i - joint_point^k))
    lever = k0.origin[:, None, :] - k0.joint_point[None, :, :]
    terms = qd[None, :, None] * (k0.a[None] + np.cross(k0.e[None], lever))
    v_origin = np.where(model.ancestors[:, :, None], terms, 0.0).sum(axis=1)
    assert_rel(d_dt(lambda t: kin(t).origin), v_origin, FD_RTOL, "origin velocity vs FD of origin")


@pytest.mark.parametrize("prismatic", [0.3, 0.7])
@pytest.mark.parametrize("seed,n", TREE_CASES)
def test_accelerations_are_derivatives_of_velocities(seed, n, prismatic):
    model, rng = tree(seed, n, prismatic=prismatic)
    q, qd, qdd = random_state(rng, n)
    k0 = kinematics(model, q, qd)

    def kin(t):  # path q(t) = q + t q' + t^2/2 q'', so q'(t) = q' + t q''
        return kinematics(model, q + t * qd + 0.5 * t**2 * qdd, qd + t * qdd)

    # Eq. 3d: x''^i = A1 q'' + x^{i,R}
    assert_rel(
        d_dt(lambda t: kin(t).com_velocity),
        k0.A1 @ qdd + k0.com_accel_R,
        FD_RTOL,
        "com acceleration vs FD of com_velocity",
    )
    # Eq. 3c: omega'^i = A2 q'' + omega^{i,R}
    assert_rel(d_dt(lambda t: kin(t).omega), k0.A2 @ qdd + k0.omega_R, FD_RTOL, "angular acceleration vs FD of omega")
    # the remainders are the q''-free parts: with q'' = 0 the FD gives them alone
    k_free = lambda t: kinematics(model, q + t * qd, qd)  # noqa: E731
    assert_rel(d_dt(lambda t: k_free(t).com_velocity), k0.com_accel_R, FD_RTOL, "x^R vs FD at q'' = 0")
    # omega^R = sum q'_k omega^k x e^k vanishes for chains of parallel axes (then only
    # round-off remains), so it is judged on its natural scale max|q'| max|omega|
    assert_rel(
        d_dt(lambda t: k_free(t).omega),
        k0.omega_R,
        FD_RTOL,
        "omega^R vs FD at q'' = 0",
        scale=max(np.abs(k0.omega_R).max(), np.abs(qd).max() * np.abs(k0.omega).max()),
    )


@pytest.mark.parametrize("seed,n", TREE_CASES)
def test_orientations_are_rotations(seed, n):
    model, rng = tree(seed, n)
    T = kinematics(model, rng.normal(size=n) * 3, np.zeros(n)).T
    # products of <= n Rodrigues matrices: orthonormality drifts by ~n eps; 1e-13 is tight
    np.testing.assert_allclose(T @ T.transpose(0, 2, 1), np.broadcast_to(np.eye(3), T.shape), rtol=0, atol=1e-13)
    np.testing.assert_allclose(np.linalg.det(T), 1.0, rtol=0, atol=1e-13)


@pytest.mark.parametrize("seed,n", TREE_CASES)
def test_assembling_configuration(seed, n):
    model, rng = tree(seed, n)
    kin = kinematics(model, np.zeros(n), rng.normal(size=n))
    # at q = 0 all frames are parallel to the base: exact identities (no arithmetic)
    np.testing.assert_array_equal(kin.T, np.broadcast_to(np.eye(3), (n, 3, 3)))
    expected_origin = model.ancestors.astype(float) @ model.origin  # sum of joint origins along each chain
    # sums of <= n terms in a different order: a few ulps of |origin| ~ 1
    np.testing.assert_allclose(kin.origin, expected_origin, rtol=0, atol=1e-14)
    np.testing.assert_allclose(kin.joint_point, expected_origin, rtol=0, atol=1e-14)
    np.testing.assert_allclose(kin.com, expected_origin + model.com, rtol=0, atol=1e-14)
    # joint axes are the builder's axes, split by kind
    rev = model.is_revolute[:, None]
    np.testing.assert_array_equal(kin.e, np.where(rev, model.axis, 0.0))
    np.testing.assert_array_equal(kin.a, np.where(rev, 0.0, model.axis))


def test_assembling_configuration_matches_builder():
    b = rfemb.model.TreeBuilder(gravity=(0, 0, -9.81))
    j0 = b.revolute("a", parent=None, axis="z", origin=(0.1, 0.0, 0.0))
    j1 = b.prismatic("b", parent=j0, axis="x", origin=(0.0, 0.2, 0.0))
    j2 = b.revolute("c", parent=j1, axis="y", origin=(0.0, 0.0, 0.3))
    j3 = b.revolute("d", parent=j0, axis="x", origin=(0.0, -0.4, 0.0))
    for j in (j1, j2, j3):
        b.add_mass(j, mass=1.0, com=(0.05, 0.0, 0.0))
    expected = np.array([b.joint_position(j) for j in range(b.n)])
    model = b.compile()
    kin = kinematics(model, np.zeros(4), np.zeros(4))
    np.testing.assert_allclose(kin.origin, expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(kin.origin[2], [0.1, 0.2, 0.3], rtol=0, atol=1e-15)
    # a slide p of joint b moves b, c along x (its axis) and leaves a, d in place
    kin = kinematics(model, np.array([0.0, 0.25, 0.0, 0.0]), np.zeros(4))
    np.testing.assert_allclose(
        kin.origin - expected, [[0, 0, 0], [0.25, 0, 0], [0.25, 0, 0], [0, 0, 0]], rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(kin.joint_point[1], expected[1], rtol=0, atol=1e-15)


# --------------------------------------------------------------------------------------
# 5-6. Joint interaction loads (Eq. 5) and their projection (Eq. 6)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed,n", TREE_CASES)
def test_joint_load_projection_is_inverse_dynamics(seed, n):
    model, rng = tree(seed, n)
    q, qd, qdd = random_state(rng, n)
    f_ext, t_ext = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    kin = kinematics(model, q, qd)
    for fe, te in ((None, None), (f_ext, t_ext)):
        force, torque = joint_loads(model, q, qd, qdd, f_ext=fe, t_ext=te)
        projected = np.einsum("ia,ia->i", kin.a, force) + np.einsum("ia,ia->i", kin.e, torque)
        # the same sums, projected before or after adding q'' terms: round-off only
        assert_rel(
            projected,
            inverse_dynamics(model, q, qd, qdd, f_ext=fe, t_ext=te),
            SELF_RTOL,
            "a.f + e.t vs inverse dynamics",
        )
        # a subset of joints reports the same rows
        idx = rng.permutation(n)[: max(1, n // 2)]
        fs, ts = joint_loads(model, q, qd, qdd, idx, f_ext=fe, t_ext=te)
        np.testing.assert_array_equal(fs, force[idx])
        np.testing.assert_array_equal(ts, torque[idx])


def _check_joint_reactions(model, q, qd, qdd, what):
    pm, data, order = pin_setup(model)
    pin.forwardKinematics(pm, data, q[order])  # rnea alone does not fill data.oMi
    pin.rnea(pm, data, q[order], qd[order], qdd[order])
    force, torque = joint_loads(model, q, qd, qdd)
    kin = kinematics(model, q, qd)
    for k, i in enumerate(order):
        M = data.oMi[k + 1]
        # Pinocchio's joint frame origin is rfemb's body origin (after the slide)
        np.testing.assert_allclose(M.translation, kin.origin[i], rtol=0, atol=1e-13)
    pf = np.array([data.oMi[k + 1].rotation @ data.f[k + 1].linear for k in range(model.n)])
    pt = np.array([data.oMi[k + 1].rotation @ data.f[k + 1].angular for k in range(model.n)])
    assert_rel(force[order], pf, PIN_RTOL, f"{what}: joint forces vs Pinocchio data.f")
    assert_rel(torque[order], pt, PIN_RTOL, f"{what}: joint torques vs Pinocchio data.f")


@pytest.mark.parametrize("seed,n", TREE_CASES)
def test_joint_reactions_match_pinocchio(seed, n):
    model, rng = tree(seed, n)
    _check_joint_reactions(model, *random_state(rng, n), f"tree seed={seed} n={n}")


def test_joint_reactions_match_pinocchio_scenarios(scenario):
    _check_joint_reactions(scenario.model, *scenario_state(scenario, np.random.default_rng(13)), scenario.name)


@pytest.mark.parametrize("q,w,alpha", [(0.0, 0.0, 0.0), (0.7, 1.3, -2.1), (-2.5, -0.4, 3.0), (np.pi / 2, 2.0, 0.0)])
def test_pendulum_joint_load_by_hand(q, w, alpha):
    """Rigid pendulum about z in the vertical x-y plane, gravity -g y.

    COM at r along the body's x axis: c = r (cos q, sin q, 0),
    a_c = r alpha (-sin q, cos q, 0) - r w^2 (cos q, sin q, 0) (tangential + centripetal).
    Force from the base:  f = m (a_c - g) = m (a_c + (0, g, 0)).
    Torque about the joint (z a principal axis, so omega x I omega = 0):
    t = (0, 0, (Izz + m r^2) alpha + m g r cos q).
    """
    m, r, g, Izz = 1.7, 0.35, 9.81, 0.02
    b = rfemb.model.TreeBuilder(gravity=(0.0, -g, 0.0))
    j = b.revolute("pivot", parent=None, axis="z", origin=(0.3, -0.2, 0.1))
    b.add_mass(j, mass=m, com=(r, 0.0, 0.0), inertia=np.diag([0.01, Izz - 0.005, Izz]))
    model = b.compile()
    force, torque = joint_loads(model, np.array([q]), np.array([w]), np.array([alpha]))
    s, c = np.sin(q), np.cos(q)
    a_c = r * alpha * np.array([-s, c, 0.0]) - r * w**2 * np.array([c, s, 0.0])
    f_expected = m * (a_c + np.array([0.0, g, 0.0]))
    t_expected = np.array([0.0, 0.0, (Izz + m * r**2) * alpha + m * g * r * c])
    # a handful of flops on O(10) quantities: 1e-13 absolute is a few hundred ulps
    np.testing.assert_allclose(force[0], f_expected, rtol=0, atol=1e-13)
    np.testing.assert_allclose(torque[0], t_expected, rtol=0, atol=1e-13)
    np.testing.assert_allclose(
        inverse_dynamics(model, np.array([q]), np.array([w]), np.array([alpha])), t_expected[2:], rtol=0, atol=1e-13
    )


def test_pendulum_gyroscopic_torque_by_hand():
    """Rotor about z with a product of inertia Ixz = -P and its COM on the axis, at q = 0.

    omega = (0, 0, w), omega' = (0, 0, alpha); I omega = w (-P, 0, Izz), so
    t = I omega' + omega x (I omega) = alpha (-P, 0, Izz) + w^2 (0, -P, 0);
    gravity along the axis gives f = (0, 0, m g) and no moment about the joint."""
    P, Izz, w, alpha = 0.003, 0.05, 1.5, 0.4
    I = np.array([[0.04, 0.0, -P], [0.0, 0.03, 0.0], [-P, 0.0, Izz]])
    b = rfemb.model.TreeBuilder(gravity=(0.0, 0.0, -9.81))
    j = b.revolute("spin", parent=None, axis="z")
    b.add_mass(j, mass=2.0, com=(0.0, 0.0, 0.5), inertia=I)
    model = b.compile()
    force, torque = joint_loads(model, np.zeros(1), np.array([w]), np.array([alpha]))
    np.testing.assert_allclose(force[0], [0.0, 0.0, 2.0 * 9.81], rtol=0, atol=1e-13)
    t_expected = alpha * np.array([-P, 0.0, Izz]) + w**2 * np.array([0.0, -P, 0.0])
    # COM on the axis adds no lever moment; flops on O(1e-2) numbers: 1e-15 is ~100 ulps
    np.testing.assert_allclose(torque[0], t_expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize("p,v,acc", [(0.0, 0.0, 0.0), (0.4, -1.2, 2.5), (-0.3, 0.8, -1.0)])
def test_slider_joint_load_by_hand(p, v, acc):
    """Prismatic joint along x, COM offset d along y, gravity -g y: x_c = (p, d, 0),
    a_c = (p'', 0, 0); f = m (p'', g, 0); torque about the joint origin (0, d, 0) x f =
    (0, 0, -m d p''); the drive force is f_x = m p''."""
    m, d, g = 3.0, 0.2, 9.81
    b = rfemb.model.TreeBuilder(gravity=(0.0, -g, 0.0))
    j = b.prismatic("slide", parent=None, axis="x")
    b.add_mass(j, mass=m, com=(0.0, d, 0.0), inertia=np.diag([0.01, 0.02, 0.03]))
    model = b.compile()
    force, torque = joint_loads(model, np.array([p]), np.array([v]), np.array([acc]))
    np.testing.assert_allclose(force[0], [m * acc, m * g, 0.0], rtol=0, atol=1e-13)
    np.testing.assert_allclose(torque[0], [0.0, 0.0, -m * d * acc], rtol=0, atol=1e-13)
    np.testing.assert_allclose(
        inverse_dynamics(model, np.array([p]), np.array([v]), np.array([acc])), [m * acc], rtol=0, atol=1e-13
    )


# --------------------------------------------------------------------------------------
# 7. Energy
# --------------------------------------------------------------------------------------


def _without(model, *, gravity=False, springs=False):
    changes = {}
    if gravity:
        changes["gravity"] = np.zeros(3)
    if springs:
        changes["stiffness"] = np.zeros(model.n)
    return dataclasses.replace(model, **changes)


@pytest.mark.parametrize("seed,n", TREE_CASES)
def test_kinetic_energy_is_quadratic_form_of_mass_matrix(seed, n):
    model, rng = tree(seed, n)
    q, qd, _ = random_state(rng, n)
    free = _without(model, gravity=True, springs=True)
    M, _ = mass_matrix_and_bias(model, q, qd)
    # kinetic energy from body velocities vs q'^T M q' / 2: two different O(n^2) sums of
    # positive terms, round-off ~1e-15 relative
    np.testing.assert_allclose(mechanical_energy(free, q, qd), 0.5 * qd @ M @ qd, rtol=SELF_RTOL, atol=0)
    # with potentials: they do not depend on q', so E(q, q') - E(q, 0) is still kinetic;
    # the cancellation of O(10 J) potentials costs ~1e-15 * 10 relative
    np.testing.assert_allclose(
        mechanical_energy(model, q, qd) - mechanical_energy(model, q, np.zeros(n)),
        0.5 * qd @ M @ qd,
        rtol=1e-11,
        atol=0,
    )


# Energies are differentiated with the same fourth-order stencil d_dt and step H as the
# kinematics (truncation ~1e-15, round-off ~ eps |E| / H ~ 1e-12 relative, |E| ~ 10 J);
# measured worst 1.2e-11 (power balance); 3e-10 keeps a ~25x margin.
ENERGY_FD_RTOL = 3e-10


def _fd_gradient(fun, q):
    return np.array([d_dt(lambda t: fun(q + t * e)) for e in np.eye(len(q))])


@pytest.mark.parametrize("seed,n", TREE_CASES)
def test_gravity_potential_gradient_is_gravity_bias(seed, n):
    model, rng = tree(seed, n)
    q = rng.normal(size=n)
    zero = np.zeros(n)
    no_springs = _without(model, springs=True)
    grad = _fd_gradient(lambda x: mechanical_energy(no_springs, x, zero), q)
    # F(q, 0) holds only gravity: M q'' + dV/dq = Q
    _, F0 = mass_matrix_and_bias(model, q, zero)
    assert_rel(grad, F0, ENERGY_FD_RTOL, "dV_gravity/dq vs F(q, 0)")
    # the spring part of the energy is the potential of the spring forces in Q
    springs_only = _without(model, gravity=True)
    grad_s = _fd_gradient(lambda x: mechanical_energy(springs_only, x, zero), q)
    assert_rel(grad_s, -model.spring_damper_forces(q, zero), ENERGY_FD_RTOL, "dV_spring/dq vs -k (q - rest)")


@pytest.mark.parametrize("seed,n", TREE_CASES)
def test_power_balance(seed, n):
    """d/dt (T + V_gravity) = q' . Q along q(t) = q + t q' + t^2/2 q'', where Q is the joint
    force of inverse dynamics (Coriolis, centrifugal and gravity terms of F all enter)."""
    model, rng = tree(seed, n)
    q, qd, qdd = random_state(rng, n)
    no_springs = _without(model, springs=True)

    def energy(t):
        return mechanical_energy(no_springs, q + t * qd + 0.5 * t**2 * qdd, qd + t * qdd)

    dEdt = d_dt(energy)
    Q = inverse_dynamics(model, q, qd, qdd)
    power = qd @ Q
    # the power is a sum of terms q'_i Q_i of both signs; judge on the largest term
    scale = np.abs(qd * Q).max()
    assert_rel(dEdt, power, ENERGY_FD_RTOL, "dE/dt vs q'.Q", scale=scale)
    if n >= 5:  # (one or two joints may have no velocity coupling at all)
        # the balance is not trivial: Coriolis/centrifugal terms matter at this state
        _, F_v = mass_matrix_and_bias(_without(model, gravity=True), q, qd)
        assert np.abs(F_v).max() > 1e-2 * np.abs(Q).max()
