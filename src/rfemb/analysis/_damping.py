"""Beam damping from a first-mode damping ratio: the loss time τ of stiffness-proportional
(Kelvin–Voigt) SDE damping, c = τ·k, that gives the system's first mode at the final pose
a requested damping ratio ζ₁ (Brent's method on ζ₁(τ); model files' ``first_mode_ratio``)."""

from __future__ import annotations

import math

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis._modes import natural_modes
from rfemb.dynamics import PartitionedSystem, linearize
from rfemb.model import Model

__all__ = ["with_first_mode_ratio"]

RATIO_DOUBLINGS = 40
"""Doublings of the loss time tried to bracket a first-mode damping ratio (2⁴⁰ × the estimate)."""


def _with_loss_time(model: Model, joints: np.ndarray, tau: float) -> Model:
    c = model.damping.copy()
    c[joints] = tau * model.stiffness[joints]
    return model.with_spring_dampers(damping=c)


def _first_mode(model: Model, drives: dict, t_stop: float):
    modes = natural_modes(linearize(PartitionedSystem(model, drives), t_stop))
    return 2.0 * math.pi * float(modes.frequencies_hz[0]), float(modes.damping_ratios[0])


def with_first_mode_ratio(model: Model, drives: dict, t_stop: float, joints, ratio: float) -> Model:
    """`model` with c = τ·k on `joints`, τ chosen so that the first mode at `t_stop` has damping ratio `ratio`.

    Args:
      model: the tree.
      drives: joint index -> drive.
      t_stop: s, the time of the final pose (robot at rest).
      joints: (k,) the SDE joints whose damping is set.
      ratio: ζ₁, 0 < ζ₁ < 1.

    Raises:
      ModelError: "found ...; expected ..." when no loss time gives the ratio.
    """
    joints = np.asarray(joints, dtype=int)
    try:
        omega, _ = _first_mode(model, drives, t_stop)
    except (ModelError, ValueError, np.linalg.LinAlgError) as err:
        raise ModelError(f"cannot be met ({err}); expected a ratio the beam's damping can give") from None
    if not (math.isfinite(omega) and omega > 0.0):
        raise ModelError(
            f"found a first mode of {omega / (2 * math.pi):g} Hz at the final pose; "
            "expected a vibrating mode (f₁ > 0) to damp"
        )

    from scipy.optimize import brentq  # imported here: scipy.optimize costs ~0.2 s at start-up

    def excess(tau: float) -> float:
        return _first_mode(_with_loss_time(model, joints, tau), drives, t_stop)[1] - ratio

    high = 2.0 * ratio / omega  # ζ ≈ τω/2 for stiffness-proportional damping
    try:
        for _ in range(RATIO_DOUBLINGS):
            if excess(high) >= 0.0:
                return _with_loss_time(model, joints, brentq(excess, 0.0, high, xtol=1e-15, rtol=1e-12))
            high *= 2.0
    except (ModelError, ValueError, np.linalg.LinAlgError) as err:
        raise ModelError(f"cannot be met ({err}); expected a ratio the beam's damping can give") from None
    raise ModelError(f"found {ratio:g}, not reached with loss times up to {high:.3g} s; expected a smaller ratio")
