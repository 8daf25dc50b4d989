"""Prescribed motions of driven joints: exact q(t), q'(t), q''(t), no servo, no penalty.

A drive is smooth between its `breakpoints`; the simulation restarts the integrator at
every breakpoint so that no step straddles a jump in q''. At a breakpoint itself the
piece to use is chosen by `piece`, any time strictly inside that piece (by default the
piece that starts at t).

Polynomial drives (:class:`PolynomialDrive`: :class:`Locked`, :class:`Braking`,
:class:`Piecewise`) are tables of polynomial pieces, which the compiled integrators
evaluate directly (:func:`rfemb.integrate._free_dynamics.drive_table`); :class:`Prescribed` takes any
Python motion and runs on SciPy's integrators.
"""

from __future__ import annotations

import abc
import bisect
import math
import typing
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from rfemb._errors import ModelError

if typing.TYPE_CHECKING:  # scipy.interpolate is imported when a Piecewise drive is made (0.4 s)
    from scipy.interpolate import PPoly

__all__ = [
    "AbstractDrive",
    "PolynomialDrive",
    "Locked",
    "Braking",
    "Piecewise",
    "Prescribed",
    "braking_profile",
    "evaluate_pieces",
    "CONTINUITY_RTOL",
]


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


class PolynomialDrive(AbstractDrive):
    """A drive made of polynomial pieces: the form the compiled integrators evaluate.

    Its table :attr:`pieces` (P, D + 2) holds one row per piece, ``[s_i, a_0, a_1, ..., a_D]``:
    on piece i, q(t) = Σ_p a_p (t - s_i)^p (rad or m, t in s). Piece i is the one whose
    start is the last s_i ≤ `piece` (the time that chooses the piece, default t); the
    first piece also applies before s_0, the last (a constant: the joint at rest) for
    ever. Starts are non-decreasing. Python (:meth:`__call__`, :func:`evaluate_pieces`)
    and the compiled kernel (:func:`rfemb.integrate._free_dynamics.drive_table`) evaluate the table with the
    same operations in the same order, so they agree bit for bit.
    """

    vectorized: typing.ClassVar[bool] = True

    @property
    @abc.abstractmethod
    def pieces(self) -> np.ndarray:
        """(P, D + 2) read-only table of the pieces (see the class docstring)."""

    def __call__(self, t, piece=None):
        at = t if piece is None else piece
        if isinstance(t, (float, int)) and isinstance(at, (float, int)):  # one time: Python floats, fast
            starts, rows = self._rows
            start, (q, qd, qdd) = rows[max(bisect.bisect_right(starts, at) - 1, 0)]
            tau = t - start
            return _polyval(q, tau), _polyval(qd, tau), _polyval(qdd, tau)
        return evaluate_pieces(self.pieces, t, at)

    @cached_property
    def _rows(self) -> tuple[list, list]:
        """(starts, [(start, :func:`_derivative_coefficients`) per piece]) as Python floats."""
        table = self.pieces.tolist()
        return [row[0] for row in table], [(row[0], _derivative_coefficients(row[1:])) for row in table]


def evaluate_pieces(pieces: np.ndarray, t, at):
    """(q, q', q'') of a piece table (P, D + 2) at times t, on the pieces holding `at`.

    t and `at`: arrays of one shape, or a scalar `at` for an array t.
    """
    row = pieces[np.maximum(np.searchsorted(pieces[:, 0], at, side="right") - 1, 0)]
    tau = t - row[..., 0]
    q, qd, qdd = _derivative_coefficients(np.moveaxis(row[..., 1:], -1, 0))
    return _polyval(q, tau), _polyval(qd, tau), _polyval(qdd, tau)


def _derivative_coefficients(a):
    """Coefficients of q, q', q'' for q = Σ_p a_p τ^p, a = (a_0, ..., a_D) (numbers or arrays),
    each highest power first: (a_D .. a_0), (D a_D .. 1 a_1), (D(D-1) a_D .. 2 a_2)."""
    top = len(a) - 1
    return (
        [a[p] for p in range(top, -1, -1)],
        [p * a[p] for p in range(top, 0, -1)],
        [p * (p - 1) * a[p] for p in range(top, 1, -1)],
    )


def _polyval(coefficients, tau):
    """Σ_r coefficients[r] τ^(R - 1 - r) by Horner's scheme from 0.0, highest power first
    (numbers, or arrays broadcasting with τ); :func:`rfemb.integrate._free_dynamics.driven_motion` does the
    same operations in the same order."""
    value = 0.0
    for c in coefficients:
        value = value * tau + c
    return value


def _read_only(rows) -> np.ndarray:
    table = np.array(rows, dtype=np.float64)
    table.setflags(write=False)
    return table


@typing.final
@dataclass(frozen=True)
class Locked(PolynomialDrive):
    """Joint held at `value` (rad or m): one constant piece."""

    value: float = 0.0

    def __post_init__(self):
        if not math.isfinite(self.value):
            raise ModelError(f"Locked: `value` must be finite, got {self.value!r}")

    @cached_property
    def pieces(self):
        return _read_only([[0.0, self.value]])


@typing.final
@dataclass(frozen=True)
class Braking(PolynomialDrive):
    """The paper's braking profile (DESIGN §3): three quadratic pieces.

    Phase A, t < t_brake: constant speed `speed`. Phase B, t_brake ≤ t < t_brake + duration:
    constant deceleration speed/duration. Phase C: stopped, exactly at t_stop, at
    start + speed·(t_brake + duration/2).

    Attributes:
      speed: rad/s (or m/s) in phase A.  t_brake: s, start of braking t_bo ≥ 0.
      duration: s, braking length Δt_b > 0.  start: q at t = 0.
    """

    speed: float
    t_brake: float
    duration: float
    start: float = 0.0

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

    @cached_property
    def pieces(self):
        """Phases A, B, C; with t_brake = 0 phase A has zero length and applies only before 0."""
        w, t0, dt, s = self.speed, self.t_brake, self.duration, self.start
        return _read_only(
            [[0.0, s, w, 0.0], [t0, s + w * t0, w, -0.5 * w / dt], [self.t_stop, s + w * (t0 + 0.5 * dt), 0.0, 0.0]]
        )


CONTINUITY_RTOL = 1e-9
"""Largest jump of q or q' at an interior breakpoint of a :class:`Piecewise`, and its
largest speed at the end, relative to the sum of the magnitudes of the polynomial terms
there (evaluating them rounds off at ~1e-16 of that sum)."""


@typing.final
@dataclass(frozen=True, eq=False)
class Piecewise(PolynomialDrive):
    """A piecewise-polynomial motion (:class:`scipy.interpolate.PPoly`), then held.

    With breakpoints x (m + 1,) and coefficients c (order + 1, m) in SciPy's convention,
    q(t) = Σ_r c[r, i] (t - x_i)^(order - r) on [x_i, x_{i+1}) (rad or m, t in s). Before
    x_0 = 0 the first piece continues; from x_m on the joint is held at q(x_m), so its
    speed there must be 0. q and q' must be continuous at the breakpoints (to
    :data:`CONTINUITY_RTOL`); q'' may jump at every breakpoint, the last included (as
    :class:`Braking`'s does at its stop), and the simulation restarts there.

    Construct with :meth:`from_ppoly`, :meth:`polynomial` or :meth:`tabulated` (or
    ``Piecewise(pp)``); the drive keeps its own copy of the polynomial.

    Attributes:
      ppoly: the motion on [0, x_m] (a scalar-valued PPoly).
    """

    ppoly: PPoly

    def __post_init__(self):
        from scipy.interpolate import PPoly

        if not isinstance(self.ppoly, PPoly):
            raise ModelError(f"Piecewise: expected a scipy.interpolate.PPoly, got {type(self.ppoly).__name__}")
        x = _finite_array("breaks", self.ppoly.x, 1)
        c = _finite_array("coefficients", self.ppoly.c, 2)
        _check_pieces(x, c)
        object.__setattr__(self, "ppoly", PPoly(c, x))

    @classmethod
    def from_ppoly(cls, pp: PPoly) -> Piecewise:
        """The motion of `pp` (e.g. a :class:`scipy.interpolate.CubicSpline`) on [0, x_m], then held."""
        return cls(pp)

    @classmethod
    def polynomial(cls, breaks, coefficients) -> Piecewise:
        """From breakpoints (m + 1,) s and coefficients (order + 1, m), SciPy's convention."""
        from scipy.interpolate import PPoly

        x = _finite_array("breaks", breaks, 1)
        c = _finite_array("coefficients", coefficients, 2)
        _check_pieces(x, c)
        return cls(PPoly(c, x))

    @classmethod
    def tabulated(cls, t, q, *, speed_start: float = 0.0, speed_end: float = 0.0) -> Piecewise:
        """The clamped cubic spline through samples q (N,) at times t (N,), N ≥ 2, t[0] = 0.

        speed_start: q'(0), rad/s (m/s).  speed_end: q'(t[-1]); the joint is held at q[-1]
        afterwards, so it must be 0.
        """
        t = _finite_array("t", t, 1)
        q = _finite_array("q", q, 1)
        if q.size != t.size:
            raise ModelError(f"Piecewise.tabulated: `q` must have one sample per time ({t.size}), got {q.size}")
        _check_breaks("t", t)
        for key, val in (("speed_start", speed_start), ("speed_end", speed_end)):
            if not isinstance(val, (int, float, np.floating, np.integer)) or not math.isfinite(val):
                raise ModelError(f"Piecewise.tabulated: `{key}` must be a finite number, got {val!r}")
        if speed_end != 0.0:
            raise ModelError(
                f"Piecewise.tabulated: `speed_end` must be 0 (the joint is held at its last sample "
                f"from t = {t[-1]:g} s on), got {speed_end!r}"
            )
        from scipy.interpolate import CubicSpline

        return cls(CubicSpline(t, q, bc_type=((1, float(speed_start)), (1, 0.0))))

    @property
    def duration(self) -> float:
        """s, the last breakpoint x_m: the joint is at rest from then on."""
        return float(self.ppoly.x[-1])

    @property
    def end_value(self) -> float:
        """q(x_m), rad or m: where the joint is held."""
        return float(self.pieces[-1, 1])

    @property
    def breakpoints(self):
        return tuple(float(b) for b in self.ppoly.x[1:])

    @cached_property
    def pieces(self):
        x, c = self.ppoly.x, self.ppoly.c
        m = c.shape[1]
        rows = np.zeros((m + 1, c.shape[0] + 1))
        rows[:, 0] = x
        rows[:m, 1:] = c[::-1].T
        rows[m, 1] = _polyval(c[:, -1], x[-1] - x[-2])  # the last piece at its end
        return _read_only(rows)


def _finite_array(name: str, value, ndim: int) -> np.ndarray:
    """`value` as a float array with `ndim` dimensions and finite entries, else ModelError."""
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"Piecewise: `{name}` must be a {ndim}-D array of numbers, got {value!r}") from None
    if a.ndim != ndim:
        raise ModelError(f"Piecewise: `{name}` must be a {ndim}-D array, got shape {a.shape}")
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        where = tuple(int(i) for i in bad[0])
        index = ", ".join(map(str, where))
        raise ModelError(f"Piecewise: `{name}` must be finite, got {name}[{index}] = {float(a[where])}")
    return a


def _check_breaks(name: str, x: np.ndarray) -> None:
    if x.size < 2:
        raise ModelError(f"Piecewise: `{name}` needs at least 2 values (one piece), got {x.size}")
    if x[0] != 0.0:
        raise ModelError(
            f"Piecewise: `{name}` must start at 0 s (a drive starts at t = 0), got {name}[0] = {float(x[0])}"
        )
    bad = np.flatnonzero(np.diff(x) <= 0.0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ModelError(
            f"Piecewise: `{name}` must be strictly increasing, got {name}[{i}] = {float(x[i])} "
            f"after {name}[{i - 1}] = {float(x[i - 1])}"
        )


def _at_piece_ends(c: np.ndarray, h: np.ndarray):
    """q and q' at the right end of every piece, with the sums of their terms' magnitudes.

    c: (order + 1, m) SciPy's coefficients; h: (m,) piece lengths. Returns
    ((q, |q| terms), (q', |q'| terms)), each (m,).
    """
    powers = np.arange(c.shape[0] - 1, -1, -1)[:, None]
    dc = (c * powers)[:-1]
    return (_polyval(c, h), _polyval(np.abs(c), h)), (_polyval(dc, h), _polyval(np.abs(dc), h))


def _check_pieces(x: np.ndarray, c: np.ndarray) -> None:
    """Breakpoints, shapes, continuity of q and q' and the end at rest of a Piecewise."""
    _check_breaks("breaks", x)
    m = x.size - 1
    if c.shape[1] != m or c.shape[0] < 1:
        raise ModelError(f"Piecewise: `coefficients` must have shape (order + 1, {m}) for {m} pieces, got {c.shape}")
    (q_end, q_size), (v_end, v_size) = _at_piece_ends(c, np.diff(x))
    q_start, v_start = c[-1], (c[-2] if c.shape[0] > 1 else np.zeros(m))
    for name, end, size, start in (("q", q_end, q_size, q_start), ("q'", v_end, v_size, v_start)):
        jump = np.abs(start[1:] - end[:-1])
        bad = np.flatnonzero(jump > CONTINUITY_RTOL * (size[:-1] + np.abs(start[1:])))
        if bad.size:
            i = int(bad[0]) + 1
            raise ModelError(
                f"Piecewise: {name} must be continuous, but at breaks[{i}] = {x[i]:g} s it jumps "
                f"from {float(end[i - 1])} to {float(start[i])}"
            )
    if abs(v_end[-1]) > CONTINUITY_RTOL * v_size[-1]:
        raise ModelError(
            f"Piecewise: the speed at the last breakpoint ({x[-1]:g} s) must be 0, since the joint "
            f"is held there, got q' = {float(v_end[-1])}"
        )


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
