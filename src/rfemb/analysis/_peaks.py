"""Peak loads over the whole motion: located on coarse samples fitted to the modes, refined on the continuous solution.

The loads of :class:`rfemb.analysis.VibrationReport` (|Q_d| of every driven joint, and at the gripper joint the
magnitudes of its Eq. 5 force and torque and of the torque's component across the beam) are smooth on every piece
between the drives' breakpoints, so their maxima are interior peaks or one-sided limits at piece ends. Each piece
is sampled so that every mode that still rings is resolved, the sampled local maxima that could hold the maximum
are refined on the continuous solution, and the largest value found is reported:

* A piece of the modal integrator (:class:`rfemb.integrate._modal.ModalPiece`) is sampled at the ends of its
  accepted steps, and inside a step wherever a mode rings, every RESOLUTION / |λ| s while it rings. A mode's
  ringing is the free part w + N/λ + N'/λ² of its modal coordinate (the rest is the quasi-static response to the
  forcing N, which the step rule resolves), decaying as e^{Re λ τ} from the step's start; it rings while its
  acceleration amplitude |λ| |V_v| |·| exceeds :data:`RINGING` of the motion's largest modal acceleration (over all
  such pieces: a piece at rest has no ringing of its own). The loads are linear in q'' (Q = M q'' + F and Eq. 5),
  so a mode's share in them is about its share in the accelerations.
* The exact linear solution after the stop (:class:`rfemb.integrate._modal.LinearResponse`) is not sampled on the
  nonlinear loads: their first-order modal amplitudes A (loads × modes) come from central differences along each
  mode at the equilibrium (4p + 1 evaluations for p mode pairs), the linear model load_eq + Re(A e^{λτ}) is
  sampled (cheaply) with every mode resolved at RESOLUTION / 2 while its amplitude in some load exceeds RINGING of
  that load's largest, and its peaks are refined on the true loads. The candidates' margin grows by the model's
  second-order miss (measured where the deviation is largest, scaled by the square of the deviation's bound,
  doubled) and by the unresolved modes' amplitudes. The piece is not sampled at all when the model's ceiling,
  |load_eq| + Σ_k |A_k| per component plus that miss, stays below the largest values sampled before the stop
  (the planar and spatial cases: their loads peak during the motion).
* Any other piece (SciPy's or Radau IIA's dense output) is sampled every ``sample_dt`` of the result.

A sampled local maximum is a candidate when the parabola through it and its neighbours, plus the interpolation
error bound from the local third divided difference (twice it), exceeds the largest value found by more than
:data:`ROUND_OFF`: an extremum between samples misses the samples by at most that much while its modes are
resolved. Candidates, the highest bounds first (:data:`MAX_CANDIDATES` per load and piece and round, on a model's
samples :data:`FIRST_CANDIDATES` in the first round, whose values then rule out most others; until none is left),
are refined by two parabolic contractions on the continuous solution (samples 1/16 and 1/256 of the bracket apart)
and a last evaluation at the vertex, so the reported peak is a value of the continuous solution within round-off of
its local maximum (tests/test_peaks.py: within 5e-14 relative of a brute-force search, 0.1 ms samples refined at
0.5 µs, on the planar, spatial and gantry scenarios, where the 1 ms grid the report sampled before missed the planar
gripper force's peak by 1.7e-4).

What can be missed: a peak between samples made by a mode that is not resolved, i.e. whose ringing stays below
RINGING of the motion's scale (the stiff SDE modes excited at a breakpoint are resolved while they ring, their
decay setting how long), so a missed peak exceeds the one found by ≲ RINGING of the load's scale; and the
quasi-static response between two steps' ends, which the step rule keeps smooth on the step's scale.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from rfemb.analysis._sampled import dense_pieces, piece_loads, state_loads
from rfemb.dynamics._frames import body_rotations
from rfemb.integrate._modal import LinearResponse, ModalPiece

__all__ = [
    "motion_peaks",
    "refined_maxima",
    "sample_times",
    "RINGING",
    "RESOLUTION",
    "ROUND_OFF",
    "FIRST_CANDIDATES",
    "MAX_CANDIDATES",
]

RINGING = 1e-3
"""Share of the motion's largest modal acceleration (of a load's scale after the stop) below which a mode is not
resolved by the samples."""
RESOLUTION = 1.5
"""rad, the phase of the fastest resolved mode between samples (2π/RESOLUTION ≈ 4.2 samples per period)."""
ROUND_OFF = 1e-12
"""Relative gain over the best value found below which a sampled peak is not refined."""
FIRST_CANDIDATES = 2
"""Peaks of one load sampled on a model (the linear one after the stop, its margin wide) refined in the first round,
the highest bounds first: their values raise the best one found, which then rules out most of the others."""
MAX_CANDIDATES = 32
"""Most sampled peaks of one load and piece refined in a later round (the highest bounds first)."""


class _Loads:
    """The loads of one result as functions of time (or of the free state): raw components and their magnitudes.

    Raw components (R = k + 9): Q_d (k), then at the gripper its force (3), torque (3) and the torque across the
    beam a × τ (3); the peaks are of the P = k + 3 scalars |Q_d|, |a × τ|, |force|, |torque| (k without a gripper).
    """

    def __init__(self, result, gripper: int | None, axis: np.ndarray | None):
        self.result, self.gripper, self.axis = result, gripper, axis
        self.k = result.driven.size
        self.pieces = dense_pieces(result)

    def raw(self, t, which) -> np.ndarray:
        """(M, R) raw components at times t (M,) on pieces `which` (M,) (one-sided limits at piece ends): in one
        compiled call on a modal result (:func:`rfemb.analysis._sampled.piece_loads`), else from the result's
        samples."""
        if t.size == 0:
            return np.empty((0, self.k + 9))
        if self.pieces is None:
            return self._raw(*self.result._samples_at(t, which))
        out = np.empty((t.size, self.k + 9))
        piece_loads(self.result._problem, self.pieces, t, which.astype(np.int64), *self._gripper, out)
        return out

    def raw_states(self, t, which, y) -> np.ndarray:
        """(M, R) raw components at times t (M,) on pieces `which` (M,) for free states y (M, 2nf) (a modal
        result's: :func:`rfemb.analysis._sampled.state_loads`)."""
        out = np.empty((t.size, self.k + 9))
        pieces = self.result._middles[which]
        state_loads(self.result._problem, t, pieces, np.ascontiguousarray(y), *self._gripper, out)
        return out

    @property
    def _gripper(self) -> tuple[int, np.ndarray]:
        """(gripper joint or -1, (3,) beam axis) as the kernels take them."""
        return (-1, np.zeros(3)) if self.gripper is None else (self.gripper, self.axis)

    def _raw(self, joints, loads) -> np.ndarray:
        Q = joints["Q"][:, self.result.driven]
        if self.gripper is None:
            return np.hstack([Q, np.zeros((Q.shape[0], 9))])
        force, torque = loads[self.gripper]
        a = body_rotations(self.result.model, joints["q"], [self.gripper])[:, 0] @ self.axis
        across = a[:, [1, 2, 0]] * torque[:, [2, 0, 1]] - a[:, [2, 0, 1]] * torque[:, [1, 2, 0]]  # a × τ
        return np.hstack([Q, force, torque, across])

    def scalars(self, raw: np.ndarray) -> np.ndarray:
        """(M, P) the magnitudes whose peaks are reported, from raw components (M, R)."""
        k = self.k
        out = np.abs(raw[:, :k])
        if self.gripper is None:
            return out
        squares = raw[:, k:] ** 2
        norms = np.sqrt(squares[:, [6, 0, 3]] + squares[:, [7, 1, 4]] + squares[:, [8, 2, 5]])  # |a × τ|, |f|, |τ|
        return np.hstack([out, norms])

    def at(self, t, which) -> np.ndarray:
        """(M, P) the magnitudes at times t on pieces `which`."""
        return self.scalars(self.raw(t, which))


def motion_peaks(result, gripper: int | None, axis: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(values (P,), times (P,) s) of the peaks of the loads' magnitudes over the whole motion (module docstring).

    Args:
      result: the :class:`rfemb.integrate.SimulationResult` (its `loads_at` holding `gripper`).
      gripper: the gripper joint's index, or None: the peaks of |Q_d| (k,) only.
      axis: (3,) the beam's unit direction in the gripper body's frame (``beam_axis``), None without a gripper.
    """
    loads = _Loads(result, gripper, axis)
    modal = [piece for piece in result.dense if isinstance(piece, ModalPiece)]
    scale = max([(np.abs(p.W) * _acceleration_gain(p)).max(initial=0.0) for p in modal], default=0.0)
    times, linear = {}, []
    for s, piece in enumerate(result.dense):
        a, b = result.segments[s]
        if isinstance(piece, LinearResponse):
            linear.append((s, piece, b))
        else:
            times[s] = (
                _modal_times(piece, scale) if isinstance(piece, ModalPiece) else sample_times(a, b, result.sample_dt)
            )
    samples = []  # (t, which, values (M, P), extra margin (P,)) of each piece, sampled in one call
    if times:
        which = [np.full(t.size, s) for s, t in times.items()]
        values = np.split(
            loads.at(np.concatenate(list(times.values())), np.concatenate(which)),
            np.cumsum([t.size for t in times.values()])[:-1],
        )
        samples = [(t, w, v, None) for t, w, v in zip(times.values(), which, values)]
    best = np.max([v.max(axis=0) for (_, _, v, _) in samples], axis=0) if samples else None
    for s, piece, b in linear:
        part = _linear_samples(loads, s, piece, b, best)
        if part is not None:
            samples.append(part)
    return refined_maxima(samples, loads.at)


def refined_maxima(samples: list, evaluate) -> tuple[np.ndarray, np.ndarray]:
    """(values (P,), times (P,) s): the continuous maxima of P signals from their samples, candidates refined.

    Args:
      samples: per smooth piece (t (M,) s ascending, which (M,) its piece index, values (M, P), extra): the
        signals' values at t, exact when `extra` is None, else a model's, whose miss is at most `extra` (P,).
      evaluate: (t (J,), which (J,)) -> (J, P) the signals' exact values (one-sided limits at a piece's ends).
    """
    true = [v for (_, _, v, extra) in samples if extra is None]
    P = samples[0][2].shape[1]
    best = np.max([v.max(axis=0) for v in true], axis=0) if true else np.full(P, -np.inf)
    when = np.full(P, np.nan)
    for t, _, v, extra in samples:
        if extra is None:
            top = v.argmax(axis=0)
            better = v[top, np.arange(P)] >= best
            when[better] = t[top[better]]
    bounds = [_peak_bounds(t, v, extra) for t, _, v, extra in samples]
    done = [np.zeros(b[0].size, dtype=bool) for b in bounds]
    first = True
    while True:
        found = _candidates(samples, bounds, best, done, first)
        first = False
        if found[0].size == 0:
            return best, when
        values, times, signals = _refine(evaluate, found)
        for value, time, r in zip(values, times, signals):
            if value > best[r]:
                best[r], when[r] = value, time


def sample_times(start: float, end: float, dt: float) -> np.ndarray:
    """(M,) s, equally spaced times covering [start, end] with spacing ≤ dt, both ends included."""
    return np.linspace(start, end, max(2, math.ceil((end - start) / dt - 1e-9) + 1))


def _acceleration_gain(piece: ModalPiece) -> np.ndarray:
    """(m,) rad/s² per unit of each modal coordinate of a modal-integrator piece: |λ| times its largest velocity
    row."""
    nf = piece.z_ref.size // 2
    return np.abs(piece.lam) * np.abs(piece.V[nf:]).max(axis=0)


def _modal_times(piece: ModalPiece, scale: float) -> np.ndarray:
    """(M,) s, the sample times of a modal-integrator piece: its steps' ends, and within a step where a mode rings
    (module docstring) a grid resolving it for as long as its ringing, decaying as e^{Re λ τ} from the step's start,
    stays above :data:`RINGING` of `scale` (rad/s², the largest modal acceleration of the result's modal pieces; the
    whole step if it still does at the step's end and the mode is not damped out within the step; :func:`_ringing`).
    """
    until = _ringing(piece.lam, piece.T, piece.W, piece.N, _acceleration_gain(piece), max(scale, 1e-300))
    h = np.diff(piece.T)
    rows = np.flatnonzero((until * np.abs(piece.lam)).max(axis=1) > RESOLUTION)
    inside, row = _graded(np.abs(piece.lam), until[rows], h[rows], RESOLUTION)
    return np.unique(np.concatenate([piece.T, piece.T[rows][row] + inside]))


@njit(cache=True, error_model="numpy")
def _ringing(lam, T, W, N, gain, scale):
    """(steps, m) s, how long each mode rings in each step of a modal piece (steps T (steps + 1,), modal states W and
    remainders N (steps + 1, m), rates lam (m,); gain (m,) :func:`_acceleration_gain`, scale rad/s²): its free part
    w + N/λ + N'/λ² (N' the step's slope of N) has the share |free| gain / scale of the motion's modal acceleration,
    decaying at σ = max(-Re λ, 0), and rings until that share falls to RINGING (log(share/RINGING)/σ, at most the
    step), or through the step if it still rings at the step's end, unless σ h > log(1/RINGING): then that is the
    quasi-static estimate's error on a long step (forcing on the mode's own time scale would have shortened the
    steps)."""
    steps, m = T.size - 1, lam.size
    share = np.empty((steps + 1, m))
    for k in range(steps + 1):
        j = min(k, steps - 1)  # the last time takes its step's slope
        for i in range(m):
            free = W[k, i]
            if abs(lam[i]) > 0:
                free += N[k, i] / lam[i] + (N[j + 1, i] - N[j, i]) / (T[j + 1] - T[j]) / (lam[i] * lam[i])
            share[k, i] = abs(free) * gain[i] / scale
    until = np.zeros((steps, m))
    for k in range(steps):
        h = T[k + 1] - T[k]
        for i in range(m):
            decay = max(-lam[i].real, 0.0)
            if share[k + 1, i] > RINGING and decay * h <= -math.log(RINGING):
                until[k, i] = h
            elif share[k, i] > RINGING:
                until[k, i] = min(math.log(share[k, i] / RINGING) / decay, h)
    return until


@njit(cache=True, error_model="numpy")
def _graded(speed, until, span, resolution):
    """(times (M,) s, row (M,)): for each row r a grid over (0, span_r] whose spacing resolves at `resolution` every
    mode of |λ| `speed` (m,) 1/s up to its time until[r] (m,) s (at least one sample, at span_r): the modes sorted by
    that time cut the row into intervals, each sampled at the fastest mode still live there.

    Args:
      speed: (m,) 1/s.  until: (K, m) s.  span: (K,) s.  resolution: rad of the fastest live mode per spacing.
    """
    K, m = until.shape
    ends, count = np.empty((K, m + 2)), np.zeros((K, m + 1), dtype=np.int64)
    for r in range(K):
        order = np.argsort(until[r])
        ends[r, 0], ends[r, m + 1] = 0.0, span[r]
        for j in range(m):
            ends[r, j + 1] = min(until[r, order[j]], span[r])
        fastest = 0.0  # on the j-th interval, of the modes sorted j and later (none on the last)
        for j in range(m, -1, -1):
            if j < m:
                fastest = max(fastest, speed[order[j]])
            length = ends[r, j + 1] - ends[r, j]
            if length > 0:
                count[r, j] = max(1, math.ceil(length * fastest / resolution - 1e-9))
        if count[r].sum() == 0:  # a zero span still gives its end
            count[r, m] = 1
    times, row = np.empty(count.sum()), np.empty(count.sum(), dtype=np.int64)
    n = 0
    for r in range(K):
        for j in range(m + 1):
            if count[r, j] > 0:
                step = (ends[r, j + 1] - ends[r, j]) / count[r, j]
                for w in range(1, count[r, j] + 1):
                    times[n], row[n] = ends[r, j] + w * step, r
                    n += 1
    return times, row


def _linear_samples(loads: _Loads, s: int, response: LinearResponse, end: float, best: np.ndarray | None):
    """(t, which, values (M, P), extra margin (P,)) of the linear model of the loads on the exact linear piece s
    (from response.t0 to `end`, module docstring), or None when no load there can reach `best` (P,), the largest
    values sampled elsewhere (None if none)."""
    lam, B = response._terms  # y = z_eq + Re(B exp(λ τ))
    p = lam.size
    directions = np.concatenate([B.real.T, B.imag.T])  # (2p, 2nf)
    size = np.abs(directions).max(axis=1)
    step = np.where(size > 0, 1e-6 / np.where(size > 0, size, 1.0), 0.0)
    y = np.vstack(
        [response.z_eq, response.z_eq + step[:, None] * directions, response.z_eq - step[:, None] * directions]
    )
    t0 = np.full(y.shape[0], response.t0)
    raw = loads.raw_states(t0, np.full(y.shape[0], s), y)
    with np.errstate(divide="ignore", invalid="ignore"):
        derivative = np.where(step[:, None] > 0, (raw[1 : 2 * p + 1] - raw[2 * p + 1 :]) / (2 * step[:, None]), 0.0)
    A = derivative[:p].T + 1j * derivative[p:].T  # (R, p): raw ≈ raw_eq + Re(A exp(λ τ))
    if best is not None and np.all(_linear_ceiling(loads, response, s, raw[0], A, B) < best):
        return None
    tau, until = _linear_times(A, lam, end - response.t0)
    E = np.exp(np.outer(lam, tau))
    model = raw[0][None, :] + (A.real @ E.real - A.imag @ E.imag).T  # (M, R)
    values = loads.scalars(model)
    # second-order miss: measured at the samples of largest deviation, scaled by (deviation bound / deviation)²
    deviation = np.linalg.norm(B.real @ E.real - B.imag @ E.imag, axis=0)
    bound = 1.1 * deviation.max()  # the resolved samples' largest deviation, with a tenth for what lies between
    probe = np.argsort(deviation)[-3:]
    t = response.t0 + tau
    which = np.full(t.size, s)
    true = loads.at(t[probe], which[probe])
    ratio = (bound / np.maximum(deviation[probe], 1e-300)) ** 2
    miss = (np.abs(true - values[probe]) * ratio[:, None]).max(axis=0)
    dead = np.abs(A) @ np.where(until < tau[-1], np.exp(lam.real * np.minimum(until, tau[-1])), 0.0)  # unresolved
    extra = 2.0 * miss + loads.scalars(dead[None, :])[0]
    return t, which, values, extra


def _linear_ceiling(loads: _Loads, response: LinearResponse, s: int, raw_eq, A, B) -> np.ndarray:
    """(P,) an upper bound of the loads on the exact linear piece s: of the linear model, every component at most
    |raw_eq| + Σ_k |A_k| (raw_eq (R,), A (R, p)), plus twice its second-order miss at the start (where the deviation
    Re Σ_k B_k is about largest), scaled by the square of the deviation's bound Σ_k |B_k| over it (B (2nf, p))."""
    start = np.array([response.t0])
    true = loads.at(start, np.array([s]))[0]
    model = loads.scalars((raw_eq + A.real.sum(axis=1))[None, :])[0]
    deviation = max(np.linalg.norm(B.real.sum(axis=1)), 1e-300)
    ratio = (np.linalg.norm(B, axis=0).sum() / deviation) ** 2
    return loads.scalars((np.abs(raw_eq) + np.abs(A).sum(axis=1))[None, :])[0] + 2.0 * ratio * np.abs(true - model)


def _linear_times(A: np.ndarray, lam: np.ndarray, span: float) -> tuple[np.ndarray, np.ndarray]:
    """(times (M,) s after the start, until (p,) s): a grid over [0, span] resolving at RESOLUTION / 2 every mode
    until its amplitude in every load falls below RINGING of that load's largest (A (R, p), rates lam (p,))."""
    size = np.abs(A)
    scale = size.max(axis=1, keepdims=True)
    share = (size / np.where(scale > 0, scale, 1.0)).max(axis=0)  # (p,)
    decay = np.maximum(-lam.real, 0.0)
    with np.errstate(divide="ignore"):
        until = np.where(share > RINGING, np.log(share / RINGING) / decay, 0.0)
    times = _graded(np.abs(lam), until[None, :], np.array([float(span)]), 0.5 * RESOLUTION)[0]
    return np.unique(np.append(0.0, times)), until


def _candidates(samples, bounds, best, done, first: bool) -> list:
    """The sampled peaks to refine, as (pieces (C,), loads (C,), bracket lo (C,), hi (C,), start (C,)): those whose
    bound (`bounds`, :func:`_peak_bounds` of `samples`) exceeds the load's best value `best` (P,) by more than
    :data:`ROUND_OFF` of it (a plateau's round-off ripples are not peaks), at most
    MAX_CANDIDATES per load and piece (FIRST_CANDIDATES on a model's samples in the `first` round), not refined
    before (`done`, one flag per peak, updated)."""
    found = []
    beat = best + ROUND_OFF * np.abs(np.where(np.isfinite(best), best, 0.0))
    for (_, which, _, extra), (row, signal, bound, lo, hi, vertex), refined in zip(samples, bounds, done):
        cap = FIRST_CANDIDATES if first and extra is not None else MAX_CANDIDATES
        open_ = np.flatnonzero((bound > beat[signal]) & ~refined)
        open_ = open_[np.lexsort((-bound[open_], signal[open_]))]  # by load, highest bound first
        rank = np.arange(open_.size) - np.searchsorted(signal[open_], signal[open_])
        open_ = open_[rank < cap]
        refined[open_] = True
        found.append((which[row[open_]], signal[open_], lo[open_], hi[open_], vertex[open_]))
    return [np.concatenate(parts) for parts in zip(*found)]


def _peak_bounds(t: np.ndarray, v: np.ndarray, extra: np.ndarray | None):
    """The sampled local maxima of the samples v (M, P) at times t (M,) of one piece, E of them: (sample (E,), load
    (E,), bound (E,), bracket lo (E,), hi (E,), vertex (E,)), by sample and then load: the maximum on the bracket
    [t_{i-1}, t_{i+1}] of the parabola through the sample and its neighbours, plus twice that parabola's error bound
    from the local third divided difference and `extra` (P,) if given (:func:`_bounds`)."""
    v = np.ascontiguousarray(v)
    out = np.empty((6, v.size))
    count = _bounds(t, v, np.zeros(v.shape[1]) if extra is None else extra, out)
    row, signal = out[0, :count].astype(np.int64), out[1, :count].astype(np.int64)
    return row, signal, out[2, :count], out[3, :count], out[4, :count], out[5, :count]


@njit(cache=True, error_model="numpy")
def _bounds(t, v, extra, out):
    """:func:`_peak_bounds` into out (6, M P) (sample, load, bound, lo, hi, vertex per column); returns E.

    A sample is a local maximum when no neighbour exceeds it and one is below it (an end when its one neighbour is
    not above it). Its parabola is through the three samples centred on it (on its neighbour at an end); the error
    bound is 2 · 0.385 · max(|f[t_{i-2}..t_{i+1}]|, |f[t_{i-1}..t_{i+2}]|) · ((t_{i+1} - t_{i-1})/2)³, i.e.
    |f'''/6| max|(t - t_{i-1})(t - t_i)(t - t_{i+1})| doubled; with fewer than four samples the samples' range.
    """
    M, P = v.shape
    count = 0
    for i in range(M):
        for r in range(P):
            x = v[i, r]
            if M < 2 or (i > 0 and v[i - 1, r] > x) or (i < M - 1 and v[i + 1, r] > x):
                continue
            if 0 < i < M - 1 and not (x > v[i - 1, r] or x > v[i + 1, r]):
                continue
            left, right = max(i - 1, 0), min(i + 1, M - 1)
            vertex, estimate = t[i], x
            if M >= 3:
                c = min(max(i, 1), M - 2)
                vertex, estimate = _vertex(
                    t[c - 1], t[c], t[c + 1], v[c - 1, r], v[c, r], v[c + 1, r], t[left], t[right]
                )
            if M >= 4:
                third = max(
                    abs(_third(t, v, r, min(max(i - 2, 0), M - 4))), abs(_third(t, v, r, min(max(i - 1, 0), M - 4)))
                )
                margin = 2.0 * 0.385 * third * ((t[right] - t[left]) / 2) ** 3
            else:
                margin = v[:, r].max() - v[:, r].min()
            out[0, count], out[1, count], out[2, count] = i, r, max(estimate, x) + margin + extra[r]
            out[3, count], out[4, count], out[5, count] = t[left], t[right], vertex
            count += 1
    return count


@njit(cache=True, inline="always", error_model="numpy")
def _third(t, v, r, i):
    """The third divided difference f[t_i, ..., t_{i+3}] of signal r of samples v (M, P) at times t (M,)."""
    a = (v[i + 1, r] - v[i, r]) / (t[i + 1] - t[i])
    b = (v[i + 2, r] - v[i + 1, r]) / (t[i + 2] - t[i + 1])
    c = (v[i + 3, r] - v[i + 2, r]) / (t[i + 3] - t[i + 2])
    return ((c - b) / (t[i + 3] - t[i + 1]) - (b - a) / (t[i + 2] - t[i])) / (t[i + 3] - t[i])


@njit(cache=True, error_model="numpy")
def _parabola(t3, v3, lo, hi):
    """(vertex time (E,), value there (E,)) of the parabolas through (t3[j], v3[j]), j = 0, 1, 2 (t3, v3 (3, E)), the
    vertex clipped to [lo, hi] (E,) (:func:`_vertex`)."""
    E = t3.shape[1]
    vertex, value = np.empty(E), np.empty(E)
    for e in range(E):
        vertex[e], value[e] = _vertex(t3[0, e], t3[1, e], t3[2, e], v3[0, e], v3[1, e], v3[2, e], lo[e], hi[e])
    return vertex, value


@njit(cache=True, inline="always", error_model="numpy")
def _vertex(x0, x1, x2, y0, y1, y2, lo, hi):
    """(time, value) of the vertex of the parabola through (x0, y0), (x1, y1), (x2, y2), clipped to [lo, hi]; a
    parabola opening upwards (or through coinciding times) gives its best point (the first of the largest)."""
    d01, d12 = (y1 - y0) / (x1 - x0), (y2 - y1) / (x2 - x1)
    curve = (d12 - d01) / (x2 - x0)  # half the second derivative
    vertex = min(max(0.5 * (x0 + x1) - 0.5 * d01 / curve, lo), hi)
    value = y0 + (vertex - x0) * (d01 + curve * (vertex - x1))
    if curve < 0 and np.isfinite(value):
        return vertex, value
    if y0 >= y1 and y0 >= y2:
        return x0, y0
    return (x1, y1) if y1 >= y2 else (x2, y2)


def _refine(evaluate, found: list):
    """(values, times, load indices) of the candidates `found` (:func:`_candidates`) refined on the continuous
    solution: two parabolic contractions (points 1/16 and 1/256 of the bracket apart) and a last evaluation at the
    vertex."""
    which, signal, lo, hi, centre = found
    rows = np.arange(signal.size)
    best_v, best_t = np.full(signal.size, -np.inf), centre.copy()
    spacing = (hi - lo) / 16
    for _ in range(2):
        t3 = np.clip(centre[None, :] + np.array([-1.0, 0.0, 1.0])[:, None] * spacing[None, :], lo, hi)
        # each candidate's three points in a row: on a modal piece they share the step's interpolation miss
        values = evaluate(t3.T.ravel(), np.repeat(which, 3)).reshape(signal.size, 3, -1)
        v3 = np.ascontiguousarray(values[rows, :, signal].T)  # (3, C)
        top = v3.argmax(axis=0)
        better = v3[top, rows] > best_v
        best_v[better], best_t[better] = v3[top, rows][better], t3[top, rows][better]
        centre, _ = _parabola(t3, v3, t3[0], t3[2])
        spacing = spacing / 16
    last = evaluate(centre, which)[rows, signal]
    better = last > best_v
    best_v[better], best_t[better] = last[better], centre[better]
    return best_v, best_t, signal
