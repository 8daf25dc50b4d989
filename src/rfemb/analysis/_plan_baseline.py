"""Point-to-point motions that ignore the beam: the time-optimal one and its ZV-shaped version.

Both move the joints along the straight line from q₀ to q₁ in joint space, q(t) = q₀ + s(t)(q₁ - q₀),
every joint on one normalised profile s from 0 to 1 at rest to rest, so the joints' limits are
the profile's divided by |Δq_j|: s' ≤ min_j v_j/|Δq_j|, and likewise for s'' and s'''.

* :func:`time_optimal_drives`: the minimum-time rest-to-rest profile under these three bounds,
  the jerk-limited "double S" (jerk ±J or 0 on up to seven pieces: the bounds on s'' and s' are each
  reached or the jerk's pieces meet), closed form; given a longer duration, the same profile slowed
  down by time scaling (s(t·T_min/T): every peak lower).
* :func:`zv_drives`: the profile convolved with the two-impulse ZV shaper of the beam's first mode
  at the final pose (impulses 1/(1 + K) and K/(1 + K), K = exp(-ζπ/√(1 - ζ²)), half a damped
  period apart): positive impulses summing to 1, so its peaks are within the same bounds; it lasts
  half a damped period longer.

The drives are exact piecewise cubics (:class:`rfemb.model.Piecewise`); :func:`motion_scenario` makes
the scenario that runs them.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis._plan_linear import held_pose
from rfemb.analysis._scenario import Scenario
from rfemb.model import Locked, Piecewise

__all__ = [
    "double_s",
    "time_optimal_drives",
    "min_jerk_drives",
    "zv_drives",
    "zv_shaper",
    "motion_scenario",
    "jerk_profile",
]

_KEYS = ("velocity", "acceleration", "jerk")


def double_s(velocity: float, acceleration: float, jerk: float) -> tuple[np.ndarray, np.ndarray]:
    """The minimum-time rest-to-rest profile from 0 to 1 under |s'| ≤ V, |s''| ≤ A, |s'''| ≤ J.

    Args:
      velocity, acceleration, jerk: V (1/s), A (1/s²), J (1/s³), each > 0.
    Returns:
      (breaks (m + 1,) s from 0, jerks (m,) 1/s³): s''' is constant on each piece.
    """
    V, A, J = (float(v) for v in (velocity, acceleration, jerk))
    if not all(math.isfinite(v) and v > 0 for v in (V, A, J)):
        raise ModelError(f"double_s: the bounds must be finite and > 0, got {(velocity, acceleration, jerk)!r}")
    if V * J >= A * A:  # the acceleration bound is reached before the velocity bound
        Tj, Ta = A / J, A / J + V / A
    else:
        Tj = math.sqrt(V / J)
        Ta = 2.0 * Tj
    Tv = 1.0 / V - Ta
    if Tv < 0.0:  # the velocity bound is not reached
        Tv, Tj = 0.0, A / J
        Ta = 0.5 * (Tj + math.sqrt(Tj * Tj + 4.0 / A))
        if Ta < 2.0 * Tj:  # nor the acceleration bound
            Tj = (0.5 / J) ** (1.0 / 3.0)
            Ta = 2.0 * Tj
    plateau = Ta - 2.0 * Tj
    pieces = [(Tj, J), (plateau, 0.0), (Tj, -J), (Tv, 0.0), (Tj, -J), (plateau, 0.0), (Tj, J)]
    pieces = [(d, j) for d, j in pieces if d > 1e-12 * Ta]
    return np.concatenate([[0.0], np.cumsum([d for d, _ in pieces])]), np.array([j for _, j in pieces])


def jerk_profile(breaks: np.ndarray, jerks: np.ndarray) -> np.ndarray:
    """(4, m) the cubic pieces of s (SciPy's PPoly convention) from rest at s = 0 with s''' = jerks (m,) on
    the pieces of `breaks` (m + 1,)."""
    h = np.diff(breaks)
    c = np.zeros((4, h.size))
    s = v = a = 0.0
    for i, (d, j) in enumerate(zip(h, jerks)):
        c[:, i] = j / 6.0, a / 2.0, v, s
        s, v, a = s + v * d + a * d * d / 2.0 + j * d**3 / 6.0, v + a * d + j * d * d / 2.0, a + j * d
    return c


def _start_and_change(scenario: Scenario, target: dict) -> tuple[list, np.ndarray, np.ndarray]:
    """(joints (sorted), q₀ (k,), Δq (k,)) of a rest-to-rest motion of held joints to `target`."""
    if not target:
        raise ModelError("`target` must name at least one joint to move")
    joints = sorted(target)
    for j in joints:
        if not isinstance(scenario.drives.get(j), Locked):
            raise ModelError(f"joint {scenario.model.names[j]!r} must be held by a Locked drive to move to a target")
    q0 = np.array([scenario.drives[j].value for j in joints])
    return joints, q0, np.array([float(target[j]) for j in joints]) - q0


def _line(scenario: Scenario, target: dict, limits) -> tuple[list, np.ndarray, np.ndarray, tuple]:
    """(joints, q₀ (k,), Δq (k,), (V, A, J) of s) of the straight-line motion to `target`."""
    joints, q0, dq = _start_and_change(scenario, target)
    moving = np.abs(dq) > 0.0
    if not moving.any():
        raise ModelError("`target` equals the start pose: there is no motion")
    bounds = []
    for key in _KEYS:
        values = limits.values(key, len(joints))
        if values is None:
            raise ModelError(f"the time-optimal motion needs {'an' if key[0] in 'aeiou' else 'a'} {key} limit")
        bounds.append(float(np.min(values[moving] / np.abs(dq[moving]))))
    return joints, q0, dq, tuple(bounds)


def _drives(joints, q0, dq, breaks, coefficients) -> dict:
    """joint -> Piecewise q₀ + Δq s(t)."""
    out = {}
    for j, start, change in zip(joints, q0, dq):
        c = coefficients * change
        c[-1] += start
        out[j] = Piecewise.polynomial(breaks, c)
    return out


def time_optimal_drives(scenario: Scenario, target: dict, limits, *, duration: float | None = None) -> dict:
    """joint -> :class:`rfemb.model.Piecewise`: the synchronised minimum-time motion to `target`.

    Args:
      scenario: the joints of `target` held by :class:`rfemb.model.Locked` drives (the start pose).
      target: {joint index: end position rad (m)}.
      limits: :class:`rfemb.analysis.Limits` with velocity, acceleration and jerk bounds (per joint of
        `target`, sorted order).
      duration: s; default the minimum time; longer: the minimum-time profile time-scaled to it.
    """
    joints, q0, dq, bounds = _line(scenario, target, limits)
    breaks, jerks = double_s(*bounds)
    if duration is not None:
        factor = float(duration) / breaks[-1]
        if not factor >= 1.0 - 1e-12:
            raise ModelError(f"`duration` must be ≥ the minimum time {breaks[-1]:.6g} s, got {duration!r}")
        breaks, jerks = breaks * factor, jerks / factor**3
    return _drives(joints, q0, dq, breaks, jerk_profile(breaks, jerks))


def min_jerk_drives(scenario: Scenario, target: dict, duration: float) -> dict:
    """joint -> :class:`rfemb.model.Piecewise`: the minimum-jerk rest-to-rest motion to `target` in `duration` s,
    q₀ + Δq (10 τ³ - 15 τ⁴ + 6 τ⁵) with τ = t/T (the reference motion without limits).

    Args:
      scenario: the joints of `target` held by :class:`rfemb.model.Locked` drives (the start pose).
      target: {joint index: end position rad (m)}.
      duration: T, s.
    """
    T = float(duration)
    if not (math.isfinite(T) and T > 0.0):
        raise ModelError(f"`duration` must be a finite number > 0 s, got {duration!r}")
    quintic = np.array([6.0, -15.0, 10.0, 0.0, 0.0, 0.0]) / T ** np.arange(5, -1, -1)  # highest power first
    joints, q0, dq = _start_and_change(scenario, target)
    return _drives(joints, q0, dq, np.array([0.0, T]), quintic[:, None].copy())


def zv_shaper(scenario: Scenario, target: dict) -> tuple[np.ndarray, np.ndarray]:
    """((2,) impulse times s, (2,) amplitudes) of the ZV shaper of the first mode at the final pose."""
    driven = scenario.system.driven
    pose = np.array([target.get(int(j), getattr(scenario.drives[int(j)], "value", 0.0)) for j in driven])
    lam = held_pose(scenario, pose).lam
    first = lam[np.argmin(np.where(lam.imag > 0, np.abs(lam), np.inf))]
    omega, zeta = float(first.imag), float(-first.real / abs(first))
    K = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))
    return np.array([0.0, math.pi / omega]), np.array([1.0, K]) / (1.0 + K)


def zv_drives(scenario: Scenario, target: dict, limits, *, duration: float | None = None) -> dict:
    """joint -> :class:`rfemb.model.Piecewise`: the minimum-time motion (:func:`time_optimal_drives`) ZV-shaped.

    duration: s, the shaped motion's; default the minimum time plus the shaper's delay; longer: the
    unshaped profile time-scaled to `duration` less the delay, then shaped.
    """
    joints, q0, dq, bounds = _line(scenario, target, limits)
    times, amplitudes = zv_shaper(scenario, target)
    breaks, jerks = double_s(*bounds)
    if duration is not None:
        factor = (float(duration) - times[-1]) / breaks[-1]
        if not factor >= 1.0 - 1e-12:
            raise ModelError(
                f"`duration` must be ≥ the minimum time plus the ZV delay, {breaks[-1] + times[-1]:.6g} s, "
                f"got {duration!r}"
            )
        breaks, jerks = breaks * factor, jerks / factor**3
    merged = np.unique(np.concatenate([breaks + t for t in times]))
    merged = merged[np.concatenate([[True], np.diff(merged) > 1e-12 * merged[-1]])]
    middle = 0.5 * (merged[:-1] + merged[1:])
    shaped = np.zeros(middle.size)
    for t, amplitude in zip(times, amplitudes):
        piece = np.searchsorted(breaks + t, middle, side="right") - 1
        inside = (piece >= 0) & (piece < jerks.size)
        shaped[inside] += amplitude * jerks[piece[inside]]
    return _drives(joints, q0, dq, merged, jerk_profile(merged, shaped))


def motion_scenario(scenario: Scenario, drives: dict) -> Scenario:
    """`scenario` running `drives` (joint -> :class:`rfemb.model.Piecewise`) from t = 0: t_stop at their
    end, the settling time after it kept."""
    merged = dict(scenario.drives) | dict(drives)
    end = float(max(d.breakpoints[-1] for d in drives.values()))
    return dataclasses.replace(
        scenario, drives=merged, t_brake=0.0, t_stop=end, t_end=end + scenario.t_end - scenario.t_stop
    )
