"""Residual vibration after the stop, measured on the continuous solution (DESIGN §3)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ModelError
from .kinematics import frame_position
from .modal import LinearResponse
from .simulation import SimulationResult

__all__ = ["ResidualVibration", "residual_vibration", "sample_times", "observation_rows", "modal_ranges"]

SAMPLE_DT = 1e-4
"""s, spacing of the dense-output samples used by the metrics (DESIGN §3: 1e-4 s or finer)."""


def sample_times(start: float, end: float, dt: float = SAMPLE_DT) -> np.ndarray:
    """Equally spaced times covering [start, end] with spacing ≤ dt, both ends included."""
    count = max(2, math.ceil((end - start) / dt - 1e-9) + 1)
    return np.linspace(start, end, count)


@dataclass(frozen=True)
class ResidualVibration:
    """Peak-to-peak residual vibration in a window.

    Attributes:
      window: (t0, t1) s.  tip_range: m, peak-to-peak of the tip's vertical coordinate.
      joint_range: joint index (0-based) -> rad, peak-to-peak of that coordinate.
      tip_final: (3,) m, tip position at the end of the window.
    """

    window: tuple[float, float]
    tip_range: float
    joint_range: dict
    tip_final: np.ndarray


def residual_vibration(result: SimulationResult, window: tuple[float, float], *, frame: str = "tip",
                       vertical: int = 2, joints=(), dt: float = SAMPLE_DT) -> ResidualVibration:
    """Peak-to-peak of the tip's vertical coordinate and of chosen joints over `window`.

    When the window lies in an exact linear solution (the modal integrator after the
    stop), the extrema are located exactly on the modal sum (:func:`modal_ranges`), the
    tip through its Jacobian at the equilibrium. Otherwise the dense solution is sampled
    every `dt` (≤ 1e-4 s), so that for the beam's first mode (~12.6 Hz in the planar case)
    a sampled peak misses the true one by less than (2π f dt)²/8 ≈ 8e-6 of the amplitude.

    Args:
      window: (t0, t1) s inside the simulated span.  frame: the tip frame.
      vertical: index of the vertical base axis (0, 1, 2).  joints: joint indices.
    """
    lo, hi = (float(w) for w in window)
    t_lo, t_hi = result.segments[0][0], result.segments[-1][1]
    if not (t_lo <= lo < hi <= t_hi + 1e-12):
        raise ModelError(f"window {window} must be an interval inside the simulated span [{t_lo}, {t_hi}] s")
    if vertical not in (0, 1, 2):
        raise ModelError(f"`vertical` must be 0, 1 or 2, got {vertical!r}")
    if frame not in result.model.frames:
        raise ModelError(f"unknown frame {frame!r}; frames: {sorted(result.model.frames)}")
    last = result.dense[-1]
    if isinstance(last, LinearResponse) and lo >= last.t0:
        tip_range, joint_range, tip_final = _linear_ranges(result, last, (lo, min(hi, t_hi)), frame, vertical, joints)
    else:
        t = sample_times(lo, min(hi, t_hi), dt)
        q, _ = result.state(t)
        positions = frame_position(result.model, q, frame)
        tip_range, tip_final = float(np.ptp(positions[:, vertical])), positions[-1]
        joint_range = {int(j): float(np.ptp(q[:, j])) for j in joints}
    return ResidualVibration(window=(lo, hi), tip_range=tip_range, joint_range=joint_range, tip_final=tip_final)


def observation_rows(model, q_eq: np.ndarray, free: np.ndarray, frame: str, vertical: int, joints) -> np.ndarray:
    """Linear map (1 + k, 2nf) from a free-state deviation to (tip vertical, joint coordinates).

    The tip row is the frame's vertical Jacobian at the equilibrium `q_eq` (n,) by central
    differences; the neglected second-order term is ~θ_eq·δθ relative (~1e-5 for the
    paper's cases).
    """
    nf = free.size
    step = 1e-7
    probes = np.repeat(np.asarray(q_eq, dtype=float)[None, :], 2 * nf, axis=0)
    probes[np.arange(nf), free] += step
    probes[nf + np.arange(nf), free] -= step
    p = frame_position(model, probes, frame)
    rows = np.zeros((1 + len(joints), 2 * nf))
    rows[0, :nf] = (p[:nf, vertical] - p[nf:, vertical]) / (2 * step)
    index = {int(j): k for k, j in enumerate(free)}
    for r, j in enumerate(joints, start=1):
        if int(j) not in index:
            raise ModelError(f"joint {int(j) + 1} is driven; residual ranges are for free joints")
        rows[r, index[int(j)]] = 1.0
    return rows


def modal_ranges(amplitudes: np.ndarray, lam: np.ndarray, tau0: float, tau1: float, *,
                 coarse: float = 5e-4, candidates: int = 4) -> np.ndarray:
    """Exact peak-to-peak of signals s_r(τ) = Re Σ_k a_rk exp(λ_k τ) over [tau0, tau1].

    The signals are sampled every `coarse` s; the best `candidates` sampled maxima and
    minima of each are refined by Newton steps on s'(τ) = 0 (s' and s'' are analytic),
    and the window ends are candidates too, so the extrema are located exactly.

    Args:
      amplitudes: (R, m) complex modal amplitudes.  lam: (m,) complex modal rates.
    Returns:
      (R,) peak-to-peak values.
    """
    tau = sample_times(tau0, tau1, coarse)
    samples = (amplitudes @ np.exp(np.outer(lam, tau))).real  # (R, S)
    spans = np.empty(amplitudes.shape[0])
    for sign, store in ((1.0, "max"), (-1.0, "min")):
        values = sign * samples
        best = np.argsort(values, axis=1)[:, -candidates:]  # (R, c) indices of the largest samples
        t = tau[best]
        for _ in range(6):  # Newton on the derivative, kept inside the bracketing samples
            e = np.exp(t[..., None] * lam)  # (R, c, m)
            d1 = (amplitudes[:, None, :] * lam * e).sum(-1).real
            d2 = (amplitudes[:, None, :] * lam**2 * e).sum(-1).real
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.where(d2 != 0.0, d1 / d2, 0.0)
            t = np.clip(t - step, np.maximum(tau[best] - coarse, tau0), np.minimum(tau[best] + coarse, tau1))
        refined = sign * (amplitudes[:, None, :] * np.exp(t[..., None] * lam)).sum(-1).real
        extreme = np.maximum(refined.max(axis=1), values.max(axis=1))
        if store == "max":
            spans[:] = extreme
        else:
            spans += extreme
    return spans


def _linear_ranges(result: SimulationResult, response: LinearResponse, window, frame, vertical, joints):
    """Tip vertical range and joint ranges from the exact linearised solution after the stop."""
    free = result.free
    q_eq, _ = result.state([response.t0])
    q_eq[0, free] = response.z_eq[: free.size]
    rows = observation_rows(result.model, q_eq[0], free, frame, vertical, joints)
    amplitudes = (rows @ response.V) * response.c[None, :]
    spans = modal_ranges(amplitudes, response.lam, window[0] - response.t0, window[1] - response.t0)
    tip_final = frame_position(result.model, result.state([window[1]])[0][0], frame)
    return float(spans[0]), {int(j): float(spans[r]) for r, j in enumerate(joints, start=1)}, tip_final
