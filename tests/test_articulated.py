"""The O(n) hybrid dynamics pass solves the paper's partitioned equations.

`rfemb.dynamics._articulated.hybrid_accelerations` (the articulated-body recursion) gives the free joints'
accelerations of M_ff q''_f = Q_f - F_f - M_fd q''_d without forming M. Checked against that equation with M and
F of the NumPy reference (the paper's tables, `rfemb.dynamics.mass_matrix_and_bias`) on random branching trees —
revolute and prismatic joints about random axes, massless connectors — with random driven/free partitions, and
on the shipped scenarios at random states.

Error measure: backward, as tests/test_compiled.py does for the Cholesky solve: the residual of the equation over
the magnitude of its terms, max|M_ff q''_f - rhs| / max(|rhs terms| + |M_ff| |q''_f|). A forward comparison would
measure the conditioning of M_ff, not the pass. Measured worst 9.3e-16 over the trees and 1.9e-15 on the scenarios,
hence 1e-13 (50x margin); dropping the velocity products (`test_a_wrong_velocity_product_would_show`) gives
2.1e-2. The driven joints' accelerations are inputs and come back bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import random_tree  # tests/ is on sys.path under pytest
from rfemb.dynamics import joint_loads, mass_matrix_and_bias
from rfemb.dynamics._articulated import ARTICULATED_COLUMNS, hybrid_accelerations, hybrid_loads
from rfemb.dynamics._compiled import kernel_model, make_workspace
from rfemb.io import load_scenario

BACKWARD_RTOL = 1e-13


def hybrid(model, q, qd, qdd, driven, loads=()):
    """q'' (n,) with the free joints' from the pass, the spring-dampers their loads; with `loads` also
    (Q (n,), force (L, 3), moment (L, 3)) of :func:`hybrid_loads` at those joints."""
    body = kernel_model(model).arrays().body
    out = np.where(driven, qdd, np.nan)
    load = model.spring_damper_forces(q, qd)
    B = make_workspace(model.n).bodies
    scratch = np.empty((model.n + 1, ARTICULATED_COLUMNS))
    hybrid_accelerations(body, q, qd, out, load, driven.astype(np.int64), B, scratch)
    if not len(loads):
        return out
    Q, force, moment = np.empty(model.n), np.empty((len(loads), 3)), np.empty((len(loads), 3))
    hybrid_loads(body, B, scratch, Q, np.asarray(loads, dtype=np.int64), force, moment)
    return out, Q, force, moment


def backward_error(model, q, qd, out, driven) -> float:
    f, d = np.flatnonzero(~driven), np.flatnonzero(driven)
    M, F = mass_matrix_and_bias(model, q, qd)
    terms = (model.spring_damper_forces(q, qd)[f], -F[f], -M[np.ix_(f, d)] @ out[d])
    scale = sum(np.abs(x) for x in terms) + np.abs(M[np.ix_(f, f)]) @ np.abs(out[f])
    return float(np.abs(M[np.ix_(f, f)] @ out[f] - sum(terms)).max() / scale.max())


@pytest.mark.parametrize("n", (1, 2, 3, 5, 9, 13, 20, 30))
@pytest.mark.parametrize("seed", (0, 1, 2, 3))
def test_hybrid_pass_solves_the_partitioned_equations_on_random_trees(seed, n):
    rng = np.random.default_rng(100 * seed + n)
    model = random_tree(rng, n)
    driven = rng.random(n) < 0.4
    driven[0] = n > 1 and driven[0]  # a single body is free
    q, qd, qdd = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    out = hybrid(model, q, qd, qdd, driven)
    assert np.array_equal(out[driven], qdd[driven])
    assert np.isfinite(out).all()
    assert backward_error(model, q, qd, out, driven) <= BACKWARD_RTOL


@pytest.mark.parametrize("name", ["planar", "spatial", "panda-strip"])
def test_hybrid_pass_on_the_scenarios(name):
    scenario = load_scenario(name)
    model, n = scenario.model, scenario.model.n
    driven = np.zeros(n, dtype=bool)
    driven[list(scenario.drives)] = True
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.normal(size=n) * np.where(driven, 1.0, 1e-2)
        qd, qdd = rng.normal(size=n), rng.normal(size=n)
        out = hybrid(model, q, qd, qdd, driven)
        assert backward_error(model, q, qd, out, driven) <= BACKWARD_RTOL


def test_a_wrong_velocity_product_would_show():
    """Non-vacuous: the same equations at q' = 0 give accelerations that differ from those at q' by ≫ the tolerance."""
    rng = np.random.default_rng(3)
    model = random_tree(rng, 9)
    driven = np.arange(9) % 3 == 0
    q, qd, qdd = rng.normal(size=9), rng.normal(size=9), rng.normal(size=9)
    moving = hybrid(model, q, qd, qdd, driven)
    resting = hybrid(model, q, np.zeros(9), qdd, driven)
    assert backward_error(model, q, qd, resting, driven) > 1e-3
    assert backward_error(model, q, qd, moving, driven) <= BACKWARD_RTOL


@pytest.mark.parametrize("n", (1, 3, 9, 20))
@pytest.mark.parametrize("seed", (0, 1))
def test_the_inverse_pass_gives_the_references_loads(seed, n):
    """Q = M q'' + F and the Eq. 5 loads of the NumPy reference at the accelerations the pass found (round-off:
    measured ≤ 8.1e-16 of their scale, bound 1e-13), and at the free joints Q is the spring-dampers' load the pass
    was given."""
    rng = np.random.default_rng(7 * seed + n)
    model = random_tree(rng, n)
    driven = rng.random(n) < 0.4
    q, qd, qdd = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    every = np.arange(n)
    out, Q, force, moment = hybrid(model, q, qd, qdd, driven, every)
    M, F = mass_matrix_and_bias(model, q, qd)
    ref_force, ref_moment = joint_loads(model, q, qd, out, every)
    scale = np.abs(M).max() * np.abs(out).max() + np.abs(F).max()
    assert np.abs(Q - (M @ out + F)).max() <= 1e-13 * scale
    np.testing.assert_allclose(Q[~driven], model.spring_damper_forces(q, qd)[~driven], rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(force, ref_force, rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(moment, ref_moment, rtol=0, atol=1e-13 * scale)
