"""Beam damping from a first-mode damping ratio: the loss time τ of stiffness-proportional
(Kelvin–Voigt) SDE damping, c = τ·k, that gives the system's first mode at the final pose
a requested damping ratio ζ₁ (Brent's method on ζ₁(τ); model files' ``first_mode_ratio``).

At the final pose the robot is at rest, so neither the equilibrium nor M and K depend on the damping, and
C = c + ∂F_f/∂q'_f: the model is linearised once, and each trial τ only replaces the joints' diagonal of C
before the modes' eigenproblem."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis._modes import natural_modes
from rfemb.dynamics import LinearModel, PartitionedSystem, linearize
from rfemb.model import Model

__all__ = ["with_first_mode_ratio"]

RATIO_DOUBLINGS = 40
"""Doublings of the loss time tried to bracket a first-mode damping ratio (2⁴⁰ × the estimate)."""


def _with_loss_time(model: Model, joints: np.ndarray, tau: float) -> Model:
    c = model.damping.copy()
    c[joints] = tau * model.stiffness[joints]
    return model.with_spring_dampers(damping=c)


def _first_mode(linear: LinearModel):
    """(ω₁ rad/s, ζ₁) of the linearisation's first mode."""
    modes = natural_modes(linear)
    return 2.0 * math.pi * float(modes.frequencies_hz[0]), float(modes.damping_ratios[0])


def _with_damping(linear: LinearModel, model: Model, joints: np.ndarray, tau: float) -> LinearModel:
    """`linear` with c = τ·k on `joints` (their diagonal of C replaced; nothing else depends on the damping)."""
    rows = np.flatnonzero(np.isin(linear.free, joints))  # a driven joint's damping does not act on the beam
    free = linear.free[rows]
    C = linear.C.copy()
    C[rows, rows] += tau * model.stiffness[free] - model.damping[free]
    return dataclasses.replace(linear, C=C)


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
        linear = linearize(PartitionedSystem(model, drives), t_stop)
        omega, _ = _first_mode(linear)
    except (ModelError, ValueError, np.linalg.LinAlgError) as err:
        raise ModelError(f"cannot be met ({err}); expected a ratio the beam's damping can give") from None
    if not (math.isfinite(omega) and omega > 0.0):
        raise ModelError(
            f"found a first mode of {omega / (2 * math.pi):g} Hz at the final pose; "
            "expected a vibrating mode (f₁ > 0) to damp"
        )

    from scipy.optimize import brentq  # imported here: scipy.optimize costs ~0.2 s at start-up

    def excess(tau: float) -> float:
        return _first_mode(_with_damping(linear, model, joints, tau))[1] - ratio

    high = 2.0 * ratio / omega  # ζ ≈ τω/2 for stiffness-proportional damping
    try:
        for _ in range(RATIO_DOUBLINGS):
            if excess(high) >= 0.0:
                return _with_loss_time(model, joints, brentq(excess, 0.0, high, xtol=1e-15, rtol=1e-12))
            high *= 2.0
    except (ModelError, ValueError, np.linalg.LinAlgError) as err:
        raise ModelError(f"cannot be met ({err}); expected a ratio the beam's damping can give") from None
    raise ModelError(f"found {ratio:g}, not reached with loss times up to {high:.3g} s; expected a smaller ratio")
