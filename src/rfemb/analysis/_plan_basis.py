"""The trajectory basis of a planned stop: each driven joint's acceleration a cubic B-spline.

On a stop of duration T cut into L equal intervals of length h = T/L, a joint's acceleration is
a(τ) = Σ_j c_j B_j(τ) (τ ∈ [0, T], s from the stop's start), with the nb = L + 3 cubic B-splines
B_j of the clamped uniform knot vector: a is C² (its jerk continuous), and its speed and position,
q'(τ) = w + ∫a and q(τ) = q₀ + w τ + ∫∫a, are C⁴ and C⁵ piecewise quintics. Every quantity used
by the planner (a, its jerk, its first and second integrals at any τ, and the end conditions) is
linear in the coefficients c, so it is a matrix of this basis (:meth:`StopBasis.matrix`), and the
drive made from c is an exact polynomial (:meth:`StopBasis.drive`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rfemb.model import Piecewise

__all__ = ["StopBasis", "DERIVATIVES"]

DERIVATIVES = {"position": -2, "velocity": -1, "acceleration": 0, "jerk": 1}
"""The order of each quantity relative to the acceleration (-2: its double integral)."""


@dataclass(frozen=True, eq=False)
class StopBasis:
    """Cubic B-splines of the acceleration on [0, duration], `intervals` equal intervals.

    Attributes:
      duration: T, s.  intervals: L ≥ 1.
    """

    duration: float
    intervals: int

    @property
    def size(self) -> int:
        """nb = L + 3, the number of basis functions (coefficients per joint)."""
        return self.intervals + 3

    @property
    def step(self) -> float:
        """h = T/L, s."""
        return self.duration / self.intervals

    @cached_property
    def starts(self) -> np.ndarray:
        """(L,) s, the intervals' starts s_l = l·h."""
        return np.arange(self.intervals) * self.step

    @cached_property
    def local(self) -> np.ndarray:
        """(nb, L, 4) b[j, l, k]: B_j(s_l + τ) = Σ_k b[j, l, k] τ^k on interval l (rad/s² per unit c)."""
        from scipy.interpolate import BSpline  # imported here: scipy.interpolate costs ~0.2 s at start-up

        knots = self.knots
        out = np.empty((self.size, self.intervals, 4))
        middle = self.starts + 0.5 * self.step  # evaluated inside each interval, Taylor-shifted to its start
        for j in range(self.size):
            spline = BSpline(knots, np.eye(self.size)[j], 3)
            values = [spline.derivative(k)(middle) if k else spline(middle) for k in range(4)]
            out[j] = _shift(np.array(values).T, -0.5 * self.step)
        return out

    @cached_property
    def _integrals(self) -> tuple[np.ndarray, np.ndarray]:
        """(P1, P2), each (nb, L + 1): ∫a and ∫∫a of each basis function at the interval ends."""
        h = self.step
        b = self.local
        k = np.arange(4)
        whole1 = (b * h ** (k + 1) / (k + 1)).sum(axis=2)  # (nb, L) ∫ over each interval
        whole2 = (b * h ** (k + 2) / ((k + 1) * (k + 2))).sum(axis=2)
        P1 = np.zeros((self.size, self.intervals + 1))
        P2 = np.zeros_like(P1)
        P1[:, 1:] = np.cumsum(whole1, axis=1)
        P2[:, 1:] = np.cumsum(whole2 + P1[:, :-1] * h, axis=1)
        return P1, P2

    def matrix(self, tau, quantity: str) -> np.ndarray:
        """(S, nb) the map from coefficients c (nb,) to one quantity at times τ (S,) s in [0, T].

        quantity: "acceleration" (a), "jerk" (a'), "velocity" (∫₀^τ a, the change of speed) or
        "position" (∫₀^τ ∫ a, the displacement beyond w·τ).
        """
        order = DERIVATIVES[quantity]
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        l = np.clip(np.floor(tau / self.step).astype(int), 0, self.intervals - 1)
        x = (tau - self.starts[l])[:, None]  # (S, 1)
        b = self.local[:, l, :]  # (nb, S, 4)
        k = np.arange(4)
        if order == 1:
            out = (b[..., 1:] * k[1:] * x ** (k[1:] - 1)).sum(axis=2)
        elif order == 0:
            out = (b * x**k).sum(axis=2)
        else:
            P1, P2 = self._integrals
            out = P1[:, l] + (b * x ** (k + 1) / (k + 1)).sum(axis=2)
            if order == -2:
                out = P2[:, l] + P1[:, l] * x[:, 0] + (b * x ** (k + 2) / ((k + 1) * (k + 2))).sum(axis=2)
        return out.T

    def end(self, quantity: str) -> np.ndarray:
        """(nb,) the quantity at τ = T (the last interval's right end)."""
        if quantity in ("velocity", "position"):
            P1, P2 = self._integrals
            return (P1 if quantity == "velocity" else P2)[:, -1].copy()
        return self.matrix([self.duration], quantity)[0]

    @cached_property
    def knots(self) -> np.ndarray:
        """(nb + 4,) s, the clamped uniform knot vector."""
        return np.concatenate([np.zeros(3), np.linspace(0.0, self.duration, self.intervals + 1), [self.duration] * 3])

    def hull(self, quantity: str) -> np.ndarray:
        """(r, nb) the map from c to the B-spline coefficients of "acceleration" (r = nb, the identity),
        "jerk" (its derivative, degree 2, r = nb - 1), "velocity" (∫₀^τ a, degree 4, r = nb + 1) or
        "position" (∫₀^τ ∫ a, degree 5, r = nb + 2; its knots :meth:`greville`'s).

        A B-spline lies within the range of its coefficients (its basis is ≥ 0 and sums to 1),
        so bounding these bounds the quantity everywhere: a sufficient condition.
        """
        t, nb = self.knots, self.size
        if quantity == "acceleration":
            return np.eye(nb)
        if quantity == "jerk":
            span = t[4 : nb + 3] - t[1:nb]  # t_{j+4} - t_{j+1}, j = 0..nb-2
            D = np.zeros((nb - 1, nb))
            D[np.arange(nb - 1), np.arange(nb - 1)] = -3.0 / span
            D[np.arange(nb - 1), np.arange(1, nb)] = 3.0 / span
            return D
        weights = (t[4 : nb + 4] - t[:nb]) / 4.0  # (t_{j+4} - t_j)/4
        velocity = np.vstack([np.zeros(nb), np.tril(np.ones((nb, nb))) * weights[None, :]])
        if quantity == "velocity":
            return velocity
        t4 = np.concatenate([[0.0], t, [self.duration]])  # the velocity's knots (degree 4)
        weights = (t4[5 : nb + 6] - t4[: nb + 1]) / 5.0
        return np.vstack([np.zeros(nb), np.cumsum(velocity * weights[:, None], axis=0)])

    def greville(self) -> np.ndarray:
        """(nb + 2,) s, the Greville abscissae of the position's degree-5 B-splines: a linear function's
        coefficients are its values there (for the constant speed's share of the position)."""
        t5 = np.concatenate([[0.0, 0.0], self.knots, [self.duration] * 2])
        return np.array([t5[i + 1 : i + 6].mean() for i in range(self.size + 2)])

    def samples(self, per_interval: int) -> np.ndarray:
        """(L·per_interval + 1,) s, equally spaced times over [0, T], both ends included."""
        return np.linspace(0.0, self.duration, self.intervals * per_interval + 1)

    def drive(self, c: np.ndarray, speed: float, start: float, t_brake: float) -> Piecewise:
        """The joint's whole motion: speed `speed` from `start` at t = 0, the stop from t_brake on.

        Args:
          c: (nb,) coefficients, rad/s² (m/s²).  speed: w, rad/s (m/s).  start: q at t = 0.
          t_brake: s, ≥ 0, when the stop begins.
        The caller makes the end speed 0 (:class:`rfemb.model.Piecewise` checks it).
        """
        acc = np.einsum("j,jlk->lk", c, self.local)  # (L, 4) acceleration per interval
        P1, P2 = self._integrals
        v = speed + c @ P1[:, :-1]  # (L,) speed at each interval's start
        q = start + speed * (t_brake + self.starts) + c @ P2[:, :-1]
        rows = np.zeros((self.intervals, 6))  # ascending powers of τ: q, q', a0/2, a1/6, a2/12, a3/20
        rows[:, 0], rows[:, 1] = q, v
        rows[:, 2:] = acc / np.array([2.0, 6.0, 12.0, 20.0])
        breaks = t_brake + np.append(self.starts, self.duration)
        if t_brake > 0.0:  # phase A at constant speed
            first = np.zeros((1, 6))
            first[0, :2] = start, speed
            rows, breaks = np.vstack([first, rows]), np.concatenate([[0.0], breaks])
        return Piecewise.polynomial(breaks, rows[:, ::-1].T)


def _shift(values: np.ndarray, offset: float) -> np.ndarray:
    """Power coefficients (…, 4) about the point x + offset from (value, d1, d2, d3) at x.

    values[..., k] is the k-th derivative of a cubic at x; returns b with
    cubic(x + offset + τ) = Σ_k b[..., k] τ^k.
    """
    d0, d1, d2, d3 = np.moveaxis(values, -1, 0)
    o = offset
    return np.stack(
        [
            d0 + d1 * o + d2 * o * o / 2 + d3 * o**3 / 6,
            d1 + d2 * o + d3 * o * o / 2,
            (d2 + d3 * o) / 2,
            np.broadcast_to(d3 / 6, d0.shape),
        ],
        axis=-1,
    )
