"""Whole-motion peak loads (rfemb.analysis._peaks) against a brute-force search of the continuous solution.

The reference samples every piece every 0.1 ms (both one-sided limits at its ends), resamples the best sample's
neighbourhood every 0.5 µs and takes the parabola through the three best of those: the sampled peak then misses the
continuous one by ~s''·(0.25 µs)² ≈ 1e-11 relative. The coarse search (steps' ends, ringing modes resolved, refined
candidates) must find the same peaks (measured: 5e-14 relative, times within 1e-8 s), and at least the 0.1 ms grid's
best sample. The reference evaluates the loads by the general path (SimulationResult's samples, the rotations by
body_rotations), the search by the compiled one of rfemb.analysis._sampled.
"""

from __future__ import annotations

import numpy as np
import pytest

from rfemb.analysis import vibration_report
from rfemb.analysis._metrics import _coordinates, _trapezoid_rms, beam_axis
from rfemb.analysis._peaks import RESOLUTION, _graded, _Loads, motion_peaks
from rfemb.io import load_scenario

FINE = 1e-4  # s, the brute-force grid
CLOSE = 5e-7  # s, the resampling around its best sample


def brute_force(result, loads: _Loads) -> tuple[np.ndarray, np.ndarray]:
    """(values (P,), times (P,)) of the reference peaks (module docstring)."""

    def evaluate(t, which):
        return loads.scalars(loads._raw(*result._samples_at(t, which)))

    times = [np.linspace(a, b, int(np.ceil((b - a) / FINE)) + 1) for a, b in result.segments]
    t = np.concatenate(times)
    which = np.concatenate([np.full(x.size, s) for s, x in enumerate(times)])
    values = evaluate(t, which)
    peaks, when = np.empty(values.shape[1]), np.empty(values.shape[1])
    for r in range(values.shape[1]):
        i = int(values[:, r].argmax())
        a, b = result.segments[which[i]]
        near = np.clip(t[i] + np.arange(-100, 101) * CLOSE, a, b)
        v = evaluate(near, np.full(near.size, which[i]))[:, r]
        k = int(np.clip(v.argmax(), 1, near.size - 2))
        lo, mid, hi = v[k - 1 : k + 2]
        curve = lo - 2 * mid + hi
        offset = 0.5 * (lo - hi) / curve if curve < 0 else 0.0
        peaks[r] = max(mid - 0.25 * (lo - hi) * offset, v.max())
        when[r] = near[k] + offset * CLOSE
        assert peaks[r] >= values[i, r]
    return peaks, when


def check_against_brute_force(scenario):
    result = scenario.simulate()
    gripper = scenario.gripper_joint
    axis = beam_axis(result.model, gripper, scenario.tip_frame)
    values, times = motion_peaks(result, gripper, axis)
    reference, when = brute_force(result, _Loads(result, gripper, axis))
    np.testing.assert_allclose(values, reference, rtol=1e-11)
    np.testing.assert_allclose(times, when, atol=1e-7)
    return result, values


@pytest.mark.slow
def test_planar_peaks_match_a_brute_force_search(planar_scenario):
    result, values = check_against_brute_force(planar_scenario)
    # the 1 ms grid the report used to sample missed the gripper force's peak by 1.7e-4 relative
    grid = result._samples_grid()
    old = _Loads(result, planar_scenario.gripper_joint, beam_axis(result.model, 2, "tip")).at(
        grid, result._piece_of(grid)
    )
    assert values[-2] > old[:, -2].max() * (1 + 1e-4)


@pytest.mark.slow
def test_spatial_peaks_match_a_brute_force_search(spatial_scenario):
    check_against_brute_force(spatial_scenario)


@pytest.mark.slow
def test_gantry_peaks_after_the_stop_match_a_brute_force_search():
    """The gantry's vertical axis peaks after the stop: located on the loads' linear model, refined on the true ones."""
    scenario = load_scenario("gantry")
    result, _ = check_against_brute_force(scenario)
    axis = beam_axis(result.model, scenario.gripper_joint, scenario.tip_frame)
    times = motion_peaks(result, scenario.gripper_joint, axis)[1]
    assert np.any(times > result.dense[-1].t0)


def test_report_without_gripper_has_the_same_torque_peaks(planar_scenario):
    result = planar_scenario.simulate()
    window = planar_scenario.window
    with_gripper = vibration_report(result, window, gripper=planar_scenario.gripper_joint)
    without = vibration_report(result, window)
    np.testing.assert_array_equal(with_gripper.peak_torques, without.peak_torques)
    assert np.isnan(without.peak_bending_moment) and np.isnan(without.peak_gripper_force)


def test_graded_grid_resolves_each_mode_while_it_rings():
    """Modes of 1000 and 100 rad/s ringing for 0.01 and 0.05 s of a 0.1 s span: spacing ≤ RESOLUTION/1000 s up to
    0.01 s, ≤ RESOLUTION/100 s up to 0.05 s, then one interval to the end."""
    times, rows = _graded(np.array([1000.0, 100.0]), np.array([[0.01, 0.05]]), np.array([0.1]), RESOLUTION)
    assert (rows == 0).all() and times[-1] == pytest.approx(0.1) and np.all(np.diff(times) > 0)
    spacing = np.diff(np.append(0.0, times))
    assert spacing[times <= 0.01 + 1e-12].max() <= RESOLUTION / 1000 + 1e-15
    assert spacing[(times > 0.01 + 1e-12) & (times <= 0.05 + 1e-12)].max() <= RESOLUTION / 100 + 1e-15
    assert np.sum(times > 0.05 + 1e-12) == 1


def test_trapezoid_rms_is_the_continuous_one_to_second_order():
    """x = sin(ωt) + 0.1 cos(5ωt), 12.6 Hz, over 1.45 s (not a whole number of periods): the RMS about the mean of
    1 ms samples by the trapezoid rule matches the continuous one (the rule on 0.7 µs samples, converged as O(h²) to
    ~1e-12) within 5.2e-6; the samples' plain standard deviation, O(h/T), misses by 5.7e-5."""
    omega, span = 2 * np.pi * 12.6, 1.45

    def signal(count):
        t = np.linspace(0.0, span, count)
        return (np.sin(omega * t) + 0.1 * np.cos(5 * omega * t))[:, None]

    exact = _trapezoid_rms(signal(2_000_001))[0]
    assert _trapezoid_rms(signal(1451))[0] == pytest.approx(exact, rel=1e-5)
    assert abs(signal(1451).std() / exact - 1) > 3e-5


def test_compiled_samples_equal_the_general_path(planar_scenario):
    """The report's compiled samples (rfemb.analysis._sampled) against SimulationResult's general path: the loads' raw
    components at times on every piece (the steps' ends, inside steps, both one-sided limits at the breakpoints,
    after the stop), for given states, and the joint coordinates, each to round-off of its largest (measured 1.3e-14,
    0 and 7e-16: the compiled dense output sums one mode of each conjugate pair, doubled)."""
    result = planar_scenario.simulate()
    gripper = planar_scenario.gripper_joint
    loads = _Loads(result, gripper, beam_axis(result.model, gripper, "tip"))
    t = np.concatenate([np.linspace(a, b, 97) for a, b in result.segments] + [result.dense[0].T])
    which = np.concatenate([np.full(97, s) for s in range(len(result.segments))] + [np.zeros(result.dense[0].T.size)])
    which = which.astype(np.int64)

    def close(got, reference):
        scale = np.abs(reference).max(axis=0)
        assert np.all(np.abs(got - reference) <= 1e-13 * np.where(scale > 0, scale, 1.0))

    close(loads.raw(t, which), loads._raw(*result._samples_at(t, which)))
    y = result.free_state(t) * (1 + 1e-3)  # states off the solution
    close(loads.raw_states(t, which, y), loads._raw(*result._samples_compiled(t, result._middles[which], y)))
    close(_coordinates(result)(t), result.state(t)[0])
