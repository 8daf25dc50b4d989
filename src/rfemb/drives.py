"""Prescribed motions of driven joints: exact q(t), q'(t), q''(t), no servo, no penalty.

A drive is smooth between its `breakpoints`; the simulation restarts the integrator at
every breakpoint so that no step straddles a jump in q''. At a breakpoint itself the
piece to use is chosen by `piece`, any time strictly inside that piece (by default the
piece that starts at t).
"""

from __future__ import annotations

import abc
import math
import typing
from dataclasses import dataclass, field

import numpy as np

from .errors import ModelError

__all__ = ["AbstractDrive", "Locked", "Braking", "Prescribed", "braking_profile"]


class AbstractDrive(abc.ABC):
    """Prescribed motion of one joint."""

    vectorized: typing.ClassVar[bool] = False
    """True when ``__call__`` accepts an array of times (with a scalar `piece`)."""

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Times (s) where q'' may jump."""
        return ()

    @abc.abstractmethod
    def __call__(self, t: float, piece: float | None = None) -> tuple[float, float, float]:
        """(q, q', q'') at time t (rad or m; /s; /s²), using the smooth piece containing `piece`."""


@typing.final
@dataclass(frozen=True)
class Locked(AbstractDrive):
    """Joint held at `value` (rad or m)."""

    value: float = 0.0
    vectorized: typing.ClassVar[bool] = True

    def __post_init__(self):
        if not math.isfinite(self.value):
            raise ModelError(f"Locked: `value` must be finite, got {self.value!r}")

    def __call__(self, t, piece=None):
        return self.value, 0.0, 0.0


@typing.final
@dataclass(frozen=True)
class Braking(AbstractDrive):
    """The paper's braking profile (DESIGN §3).

    Phase A, t < t_brake: constant speed `speed`. Phase B, t_brake ≤ t < t_brake + duration:
    constant deceleration speed/duration. Phase C: stopped, exactly at t_stop.

    Attributes:
      speed: rad/s (or m/s) in phase A.  t_brake: s, start of braking t_bo ≥ 0.
      duration: s, braking length Δt_b > 0.  start: q at t = 0.
    """

    speed: float
    t_brake: float
    duration: float
    start: float = 0.0
    vectorized: typing.ClassVar[bool] = True

    def __post_init__(self):
        for key in ("speed", "t_brake", "duration", "start"):
            if not math.isfinite(getattr(self, key)):
                raise ModelError(f"Braking: `{key}` must be finite, got {getattr(self, key)!r}")
        if self.duration <= 0.0:
            raise ModelError(f"Braking: the braking length must be > 0 s, got {self.duration!r}")
        if self.t_brake < 0.0:
            raise ModelError(f"Braking: braking cannot start before t = 0, got t_brake = {self.t_brake!r}")

    @property
    def t_stop(self) -> float:
        """s, t_bf = t_bo + Δt_b."""
        return self.t_brake + self.duration

    @property
    def breakpoints(self):
        return (self.t_brake, self.t_stop) if self.t_brake > 0.0 else (self.t_stop,)

    def __call__(self, t, piece=None):
        at = t if piece is None else piece
        w, t0, dt = self.speed, self.t_brake, self.duration
        if at < t0:  # phase A
            return self.start + w * t, w, 0.0
        if at < t0 + dt:  # phase B
            tau = t - t0
            return self.start + w * t0 + w * tau - 0.5 * w * tau * tau / dt, w * (1.0 - tau / dt), -w / dt
        return self.start + w * (t0 + 0.5 * dt), 0.0, 0.0  # phase C


@typing.final
@dataclass(frozen=True)
class Prescribed(AbstractDrive):
    """A user-supplied motion: `motion(t) -> (q, q', q'')`, smooth between `breakpoints`."""

    motion: typing.Callable[[float], tuple[float, float, float]]
    breakpoints: tuple[float, ...] = field(default=())

    def __post_init__(self):
        if not callable(self.motion):
            raise ModelError(f"Prescribed: `motion` must be callable t -> (q, q', q''), got {self.motion!r}")
        object.__setattr__(self, "breakpoints", tuple(float(b) for b in self.breakpoints))

    def __call__(self, t, piece=None):
        out = self.motion(t)
        try:
            q, qd, qdd = (float(v) for v in out)
        except (TypeError, ValueError):
            raise ModelError(f"Prescribed: `motion({t})` must return three numbers (q, q', q''), got {out!r}") from None
        if not all(map(math.isfinite, (q, qd, qdd))):
            raise ModelError(f"Prescribed: `motion({t})` returned non-finite values {(q, qd, qdd)}")
        return q, qd, qdd


def braking_profile(speeds, braking_time: float, *, equivalent_time: float, starts=None) -> list[Braking]:
    """The paper's driving profile for several joints sharing one braking period.

    Each joint i moves D_i = speeds[i]·T_eq in total whatever Δt_b, so braking starts at
    t_bo = T_eq - Δt_b/2 and stops at t_bf = T_eq + Δt_b/2.

    Args:
      speeds: (k,) phase-A speeds, rad/s.  braking_time: Δt_b, s, 0 < Δt_b ≤ 2·T_eq.
      equivalent_time: T_eq, s.  starts: (k,) q at t = 0 (default 0).
    """
    dt = float(braking_time)
    T = float(equivalent_time)
    if not math.isfinite(dt) or dt <= 0.0 or dt > 2.0 * T:
        raise ModelError(
            f"braking time must be in (0, {2.0 * T:g}] s (0 < Δt_b ≤ 2·T_eq with T_eq = {T:g} s), got {braking_time!r}"
        )
    speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
    starts = np.zeros_like(speeds) if starts is None else np.broadcast_to(np.asarray(starts, dtype=float), speeds.shape)
    return [Braking(float(w), T - 0.5 * dt, dt, float(s)) for w, s in zip(speeds, starts)]
