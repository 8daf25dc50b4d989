"""modal_ranges' early stop: a signal stops being sampled once its envelope bound lies inside its sampled range.

The extremes found are those of sampling the whole window (refined the same way), and on decaying signals the
sampling stops well before the window's end; with an undamped mode (Re λ = 0) it never stops early.
"""

from __future__ import annotations

import numpy as np
import pytest

from rfemb.analysis._metrics import _samples_until_bounded, modal_ranges, sample_times


def _signals(rng, rows: int, damping: float):
    """(amplitudes (rows, 2K), λ (2K,)): real signals of K = 3 decaying modes (conjugate pairs), 12.6 Hz and up."""
    omega = 2 * np.pi * np.array([12.6, 79.0, 221.0])
    sigma = -damping * omega
    lam = np.concatenate([sigma + 1j * omega, sigma - 1j * omega])
    a = rng.normal(size=(rows, 3)) + 1j * rng.normal(size=(rows, 3))
    a[:, 1:] *= 0.2
    return np.hstack([a, a.conj()]), lam


def _brute(amplitudes, lam, tau0, tau1, dt=1e-6):
    t = np.arange(tau0, tau1, dt)
    s = (amplitudes @ np.exp(np.outer(lam, t))).real
    return np.ptp(s, axis=1)


def test_early_stop_keeps_the_exact_ranges_and_samples_less():
    rng = np.random.default_rng(3)
    amplitudes, lam = _signals(rng, 6, damping=0.01)
    tau = sample_times(0.05, 1.5, 5e-4)
    used, highs, lows = _samples_until_bounded(amplitudes, lam, tau)
    assert used.size < 0.5 * tau.size  # measured 256 of 2901 samples (two blocks)
    assert np.all(np.isfinite(highs[:, 0])) and np.all(np.isfinite(lows[:, 0]))
    spans = modal_ranges(amplitudes, lam, 0.05, 1.5)
    # against a 1 µs brute-force sampling of the whole window: its own miss is ≤ (2π·221 Hz·1 µs)²/8 ≈ 2.4e-6
    np.testing.assert_allclose(spans, _brute(amplitudes, lam, 0.05, 1.5), rtol=3e-6, atol=0)


def test_no_early_stop_without_decay():
    rng = np.random.default_rng(4)
    amplitudes, lam = _signals(rng, 3, damping=0.0)
    tau = sample_times(0.0, 0.4, 5e-4)
    used, _, _ = _samples_until_bounded(amplitudes, lam, tau)
    assert used.size == tau.size
    np.testing.assert_allclose(modal_ranges(amplitudes, lam, 0.0, 0.4), _brute(amplitudes, lam, 0.0, 0.4), rtol=3e-6)


def test_no_signals_give_no_ranges():
    """A batch in which the linear tail accepts no case (the stiffness study's soft beams) asks for none."""
    lam = -1.0 + 10j * np.arange(1, 5)
    assert modal_ranges(np.empty((0, 4), complex), lam, 0.0, 1.0).shape == (0,)


def test_a_sweep_whose_stops_the_linear_tail_refuses_falls_back_case_by_case(monkeypatch):
    """Every case refused by the linear tail is simulated on its own; the batch path must not fail on none."""
    from rfemb.analysis import _sweep
    from rfemb.paper import planar

    monkeypatch.setattr(_sweep.LinearTail, "accepts", lambda self, states: np.zeros(len(states), dtype=bool))
    scenario = planar()
    sweep = _sweep.braking_sweep(scenario, [scenario.braking_time])
    reference = scenario.residual(scenario.simulate()).tip_range
    assert sweep.tip_range[0] == pytest.approx(reference, rel=1e-3)


def test_a_sweep_case_refused_in_its_braking_goes_alone_and_the_others_keep_the_batch(monkeypatch):
    """One case whose phase B the modal method refuses is simulated on its own and records why; the other cases
    of the batch keep their batched values to the bit (a refusal used to send every case to the general path)."""
    from rfemb.analysis import _sweep
    from rfemb.integrate._errors import ModalUnsupported
    from rfemb.paper import planar

    scenario = planar()
    times = [0.45, 0.5, 0.55]
    batched = _sweep.braking_sweep(scenario, times)
    integrate_piece = _sweep.modal.integrate_piece

    def refuse_the_middle(system, setup, t0, t1, *args, **options):
        if abs((t1 - t0) - 0.5) < 1e-9:
            raise ModalUnsupported("refused for the test")
        return integrate_piece(system, setup, t0, t1, *args, **options)

    monkeypatch.setattr(_sweep.modal, "integrate_piece", refuse_the_middle)
    sweep = _sweep.braking_sweep(scenario, times)
    assert sweep.fallbacks == (None, "refused for the test", None)
    assert sweep.tip_range[[0, 2]].tolist() == batched.tip_range[[0, 2]].tolist()
    case = scenario.with_braking(0.5)  # its own simulation's integrator is not the patched name
    assert sweep.tip_range[1] == case.residual(case.simulate()).tip_range
