"""Residual vibration after the stop, measured on the continuous solution (DESIGN §3)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ModelError
from .kinematics import frame_position
from .modal import LinearResponse
from .simulation import SimulationResult

__all__ = ["ResidualVibration", "residual_vibration", "sample_times"]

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

    The dense solution is sampled every `dt` (≤ 1e-4 s), so that for the beam's first
    mode (~12.6 Hz in the planar case) a sampled peak misses the true one by less than
    (2π f dt)²/8 ≈ 8e-6 of the amplitude.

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
    t = sample_times(lo, min(hi, t_hi), dt)
    if frame not in result.model.frames:
        raise ModelError(f"unknown frame {frame!r}; frames: {sorted(result.model.frames)}")
    last = result.dense[-1]
    if isinstance(last, LinearResponse) and lo >= last.t0:
        tip, joint_signals, tip_final = _linear_signals(result, last, t, frame, vertical, joints)
    else:
        q, _ = result.state(t)
        positions = frame_position(result.model, q, frame)
        tip, tip_final = positions[:, vertical], positions[-1]
        joint_signals = {int(j): q[:, j] for j in joints}
    return ResidualVibration(
        window=(lo, hi),
        tip_range=float(np.ptp(tip)),
        joint_range={j: float(np.ptp(v)) for j, v in joint_signals.items()},
        tip_final=tip_final,
    )


def _linear_signals(result: SimulationResult, response: LinearResponse, t, frame, vertical, joints):
    """Tip vertical coordinate and joint coordinates from the exact linearised solution.

    The tip is mapped through its Jacobian at the equilibrium (central differences); the
    neglected second-order term is ~θ_eq·δθ relative (~1e-5 for the paper's cases).
    """
    model, free = result.model, result.free
    nf = free.size
    q_eq, _ = result.state([response.t0])
    q_eq[0, free] = response.z_eq[:nf]
    step = 1e-7
    probes = np.repeat(q_eq, 2 * nf, axis=0)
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
    signals = response.observe(rows, t)
    tip_final = frame_position(model, result.state([t[-1]])[0][0], frame)
    return signals[0], {int(j): signals[r] for r, j in enumerate(joints, start=1)}, tip_final
