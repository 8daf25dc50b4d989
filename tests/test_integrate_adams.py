"""The exponential Adams steps of the modal step rule (rfemb.integrate._adams, rfemb.integrate._modal).

* The weights: the classical Adams-Bashforth (order 5) and Adams-Moulton (order 6) ones as hλ → 0, exact for a
  polynomial forcing of the predictor's and the corrector's degree at any rate and any step history, the
  φ-moments continuous where their series hands over to the recurrence.
* The stepper: a run cut into the compiled stepper's chunks equals one run to the bit (the history crosses the
  chunks), a trunk's branch equals its own run to the bit (the history travels with the branch), each piece
  restarts with ETDRK4 steps (the history never crosses a breakpoint).
* Accuracy at the default tolerance: the planar stop against the same method at 1e-10; the 200-case planar sweep
  against its converged reference (slow).
"""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np
import pytest
from scipy.integrate import quad

from rfemb.analysis import braking_sweep
from rfemb.dynamics import initial_equilibrium
from rfemb.integrate import _modal as modal
from rfemb.integrate._adams import HISTORY, adams_coefficients, adams_workspace, phi_moments
from rfemb.integrate._remainder import modal_setup
from rfemb.paper import planar

SWEEP_REFERENCE = pathlib.Path(__file__).resolve().parent.parent / "benchmarks" / "data" / "reference_sweep_planar.json"


def _weights(lam, h, nodes):
    lam = np.asarray(lam, dtype=np.complex128)
    P = np.empty((HISTORY + 1, lam.size), dtype=np.complex128)
    C = np.empty_like(P)
    adams_coefficients(lam, np.full(lam.size, -1), h, np.asarray(nodes, dtype=float), P, C, adams_workspace())
    return P, C


def test_weights_are_the_classical_adams_ones_as_the_rate_vanishes():
    """Equal steps, hλ = 1e-12: AB5 (1901, -2774, 2616, -1274, 251)/720 and AM6 (475, 1427, -798, 482, -173,
    27)/1440 (the weights move by O(hλ), measured 2e-12 off)."""
    P, C = _weights([1e-12], 1.0, [0.0, -1.0, -2.0, -3.0, -4.0])
    assert np.allclose(P[0], 1.0, rtol=0.0, atol=1e-11)
    np.testing.assert_allclose(P[1:, 0].real, np.array([1901, -2774, 2616, -1274, 251]) / 720, rtol=0, atol=1e-10)
    np.testing.assert_allclose(C[:, 0].real, np.array([475, 1427, -798, 482, -173, 27]) / 1440, rtol=0, atol=1e-10)


@pytest.mark.parametrize("rate", [-0.1, -3.0 + 40.0j, -2.0 + 900.0j, -4000.0])
def test_weights_integrate_the_forcing_polynomials_exactly(rate):
    """w' = λ w + p(t) over one step of 0.37 s from uneven history (steps 0.3, 0.15, 0.55, 0.2 s): the predictor is
    exact for p of degree 4, the corrector (its node at the step's end) for degree 5, at |hλ| from 0.04 to 1480
    (against quadrature; measured ≤ 3e-16 of the integral's scale)."""
    h, times = 0.37, np.array([0.0, -0.3, -0.45, -1.0, -1.2])
    P, C = _weights([rate], h, times / h)
    coefficients = np.random.default_rng(3).normal(size=6)
    for degree, weights, nodes in ((4, P[1:, 0], times), (5, C[:, 0], np.concatenate([[h], times]))):
        p = lambda s, c=coefficients[: degree + 1]: np.polyval(c, s)  # noqa: E731
        kernel = lambda s: np.exp((h - s) * rate) * p(s)  # noqa: E731
        exact = (
            quad(lambda s: kernel(s).real, 0, h, limit=400)[0] + 1j * quad(lambda s: kernel(s).imag, 0, h, limit=400)[0]
        )
        scale = quad(lambda s: abs(kernel(s)), 0, h, limit=400)[0]
        assert abs(weights @ p(nodes) - exact) <= 1e-12 * scale


def test_phi_moments_on_both_sides_of_the_series_hand_over():
    """h i! φ_{i+1}(z) against the series Σ_k z^k/(k + p)! summed in Python (80 terms) at |z| from 0.1 to 5, on both
    sides of |z| = 2 where the series hands over to the recurrence: within 1e-12 relative (measured 3e-15)."""
    for radius in (0.1, 1.99, 2.01, 5.0):
        for direction in (1.0, -1.0, 1j, np.exp(0.7j)):
            z = complex(radius * direction)
            got = np.empty(6, dtype=np.complex128)
            phi_moments(z, 0.5, got)
            for i in range(6):
                series = sum(z**k / math.factorial(k + i + 1) for k in range(80))
                assert abs(got[i] - 0.5 * math.factorial(i) * series) <= 1e-12 * abs(got[i])


@pytest.fixture(scope="module")
def phase_a():
    """(system, setup, z0, t_brake) of the planar stop's first smooth piece (its acceleration phase)."""
    sc = planar(0.509, 1.0)
    system = sc.system
    q0 = initial_equilibrium(system, 0.0)
    setup = modal_setup(system, q0).about(system, q0, 0.0)
    return system, setup, np.concatenate([q0, np.zeros(system.free.size)]), sc.t_brake


def test_a_run_cut_into_chunks_equals_one_run_to_the_bit(phase_a, monkeypatch):
    """The compiled stepper stores a chunk of steps per call and hands the last HISTORY rows to the next."""
    system, setup, z0, end = phase_a
    whole = modal.integrate_piece(system, setup, 0.0, end, z0, modal.MAX_STEP)
    monkeypatch.setattr(modal, "_CHUNK", 3)
    cut = modal.integrate_piece(system, setup, 0.0, end, z0, modal.MAX_STEP)
    assert whole[2] == cut[2] and whole[2].steps > 20
    np.testing.assert_array_equal(whole[0].T, cut[0].T)
    np.testing.assert_array_equal(whole[0].W, cut[0].W)
    np.testing.assert_array_equal(whole[1], cut[1])


def test_a_branch_of_a_trunk_equals_its_own_run_to_the_bit(phase_a):
    """Ends inside the ETDRK4 start, just after it and late in the piece: each branch carries its history."""
    system, setup, z0, end = phase_a
    shared = modal.trunk(system, setup, 0.0, z0, end, modal.MAX_STEP)
    ends = np.array([shared.run.T[2] + 1e-4, shared.run.T[HISTORY] + 1e-4, 0.6 * end, end])
    states, _ = shared.states(ends)
    for tau, state in zip(ends, states):
        np.testing.assert_array_equal(state, modal.integrate_piece(system, setup, 0.0, tau, z0, modal.MAX_STEP)[1])


def test_every_piece_starts_with_etdrk4_steps(phase_a):
    """A piece of HISTORY - 1 steps or fewer is ETDRK4 throughout: 1 + 4 evaluations a step, failed ones
    included; a longer one then takes one evaluation a step and one a failed step (measured 1.32 a step)."""
    system, setup, z0, end = phase_a
    run = modal.integrate_piece(system, setup, 0.0, end, z0, modal.MAX_STEP)[0]
    short = modal.integrate_piece(system, setup, 0.0, float(run.T[HISTORY - 1]), z0, modal.MAX_STEP)[2]
    assert short.steps == HISTORY - 1 and (short.evaluations - 1) % 4 == 0
    whole = modal.integrate_piece(system, setup, 0.0, end, z0, modal.MAX_STEP)[2]
    assert whole.evaluations < 1 + 4 * (HISTORY - 1) + 1.5 * (whole.steps - HISTORY + 1)


def test_the_planar_stop_at_the_default_tolerance():
    """Residual tip range and joint ranges within 1e-6 of the same method at 1e-10 (measured 6.3e-8, 5.6e-8), in
    under 450 evaluations (measured 356; ETDRK4 alone took 918 for 1.0e-6)."""
    sc = planar(0.509, 1.0)
    got, want = sc.simulate(fallback="raise"), sc.simulate(fallback="raise", step_tol=1e-10)
    a, b = sc.residual(got), sc.residual(want)
    assert abs(a.tip_range / b.tip_range - 1.0) <= 1e-6
    for joint, span in b.joint_range.items():
        assert abs(a.joint_range[joint] / span - 1.0) <= 1e-6
    assert got.nfev < 450


@pytest.mark.slow
def test_the_planar_sweep_at_the_default_tolerance():
    """The 200-case planar sweep's residual tip ranges within 1.3e-5 of the converged reference (measured 2.8e-6;
    ETDRK4 alone 1.26e-5)."""
    data = json.loads(SWEEP_REFERENCE.read_text())
    result = braking_sweep(planar(damping=1.0), np.linspace(0.40, 0.60, 200))
    assert np.abs(result.tip_range / (np.array(data["residual_tip_range_mm"]) * 1e-3) - 1.0).max() <= 1.3e-5
