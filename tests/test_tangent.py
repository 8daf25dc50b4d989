"""The free force's complex-step Jacobians (rfemb.dynamics._tangent) against the paper's NumPy reference.

K and C (the bias-only RNEA's complex step) equal central differences of the reference force on random trees to
the differences' own error (O(h²) truncation plus round-off eps·|F|/h, ~1e-8 relative at h = 1e-5 on these O(1)
trees); at a pose at rest the stiffness is symmetric (the Hessian of the potential: springs plus gravity) to
round-off, which the differences could show only to ~1e-9.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import random_tree  # tests/ is on sys.path under pytest
from rfemb.dynamics import PartitionedSystem, linearize, mass_matrix_and_bias
from rfemb.dynamics._tangent import force_jacobians
from rfemb.model import Locked


def _free_system(model, rng, driven: int = 2):
    """The tree with its first `driven` joints held at random positions, the rest free."""
    return PartitionedSystem(model, {j: Locked(float(rng.normal())) for j in range(driven)})


def _reference_force(system, q_f, qd_f):
    """Q_f - F_f (nf,) from the NumPy reference, the driven joints at rest where they are held."""
    q, qd, _ = system.full_state(0.0, q_f, qd_f, 1e-12)
    _, F = mass_matrix_and_bias(system.model, q, qd)
    f, model = system.free, system.model
    return -model.stiffness[f] * (q_f - model.rest[f]) - model.damping[f] * qd_f - F[f]


@pytest.mark.parametrize("seed", range(4))
def test_jacobians_equal_central_differences_of_the_reference(seed):
    rng = np.random.default_rng(100 + seed)
    system = _free_system(random_tree(rng, 8), rng)
    nf = system.free.size
    q_f, qd_f = rng.normal(size=nf), rng.normal(size=nf)
    K, C = force_jacobians(system, 0.0, q_f, qd_f)
    h = 1e-5
    for j, e in enumerate(np.eye(nf) * h):
        dK = -(_reference_force(system, q_f + e, qd_f) - _reference_force(system, q_f - e, qd_f)) / (2 * h)
        dC = -(_reference_force(system, q_f, qd_f + e) - _reference_force(system, q_f, qd_f - e)) / (2 * h)
        np.testing.assert_allclose(K[:, j], dK, rtol=0, atol=1e-7 * max(1.0, np.abs(K).max()))
        np.testing.assert_allclose(C[:, j], dC, rtol=0, atol=1e-7 * max(1.0, np.abs(C).max()))
    assert force_jacobians(system, 0.0, q_f, qd_f, rates=False)[1] is None


def test_stiffness_at_rest_is_symmetric(planar_scenario, spatial_scenario):
    """At the final pose (robot at rest) K = k + ∂F_f/∂q_f is the potential's Hessian: symmetric to round-off."""
    for scenario in (planar_scenario, spatial_scenario):
        K = linearize(scenario.system, scenario.t_stop).K
        assert np.abs(K - K.T).max() <= 1e-13 * np.abs(K).max()
