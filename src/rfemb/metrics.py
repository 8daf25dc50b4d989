"""Residual vibration after the stop, measured on the continuous solution (DESIGN §3)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ModelError
from .kinematics import frame_position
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
    q, _ = result.state(t)
    if frame not in result.model.frames:
        raise ModelError(f"unknown frame {frame!r}; frames: {sorted(result.model.frames)}")
    tip = frame_position(result.model, q, frame)
    return ResidualVibration(
        window=(lo, hi),
        tip_range=float(np.ptp(tip[:, vertical])),
        joint_range={int(j): float(np.ptp(q[:, j])) for j in joints},
        tip_final=tip[-1],
    )
