"""Structure-exploiting integrator for RFE beams: exponential integration in modal coordinates.

The free (SDE) dynamics M_ff(q) q''_f = -K q_f - C q'_f - F_f - M_fd q''_d are split
exactly into a constant linear part and a remainder (:mod:`rfemb.integrate._remainder`),
about a reference state z_ref = (q_ref, 0) that follows the motion:

    δ' = A δ + [0; N(t, δ)],   δ = z - z_ref,   A = [[0, I], [-M0⁻¹K, -M0⁻¹C]],
    N = q''_f(t, z_ref + δ) - (-M0⁻¹K δ_q - M0⁻¹C δ_v),

with M0 the beam's mass matrix at the reference and K, C the SDE springs and dampers. Every
smooth piece of the drives is split about the configuration where it starts; after the stop
(all drives at rest) about the final static equilibrium. A static sag therefore stays out of
δ: a beam sagging 0.1 rad vibrates about its sag, and only that vibration is δ.
A holds every stiff mode and is integrated exactly mode by mode (A = V Λ V⁻¹); N —
gravity, the inertial forcing of the robot's motion, Coriolis and centrifugal terms and
the mass matrix's change — is evaluated exactly (compiled kernel of the paper's formulation),
so the method only approximates its time dependence within a step. In modal coordinates
w' = Λ w + N(t, w) and, exactly,

    w(t + h) = e^{hΛ} w(t) + ∫₀ʰ e^{(h - s)Λ} N(t + s) ds.

Steps: exponential Adams, predict-evaluate-correct (:mod:`rfemb.integrate._adams`; Hochbruck &
Ostermann 2010, §2.5). N is replaced by the polynomial through stored values: the predictor w_p
through the remainders at the current and the four previous step times (degree 4, local error
O(h⁶)); one evaluation N_p = N(t + h, w_p); the corrector w_c through N_p and the same five
(degree 5). w_c is the state at t + h and N_p its stored remainder (no second evaluation: N_p
differs from N(t + h, w_c) by N's Jacobian times the step's error estimate). One remainder
evaluation a step, ETDRK4 (Cox & Matthews 2002) four. Step rule (error per step): e = w_c - w_p
(m,), the predictor's local error and so an upper estimate of the corrector's (local
extrapolation), mapped to the free coordinates by the bound Σ_k max_i |V_ik| |e_k| (position rows
of V), must not exceed `tol`/:data:`ADAMS_SHARE` times the scale of the free coordinates,
max(|q_ref|, |q_f(t0)|, :data:`MIN_SCALE`) rad. A step that fails is retried (one evaluation lost), and
every step's successor chosen, with h·min(:data:`ADAMS_GROWTH`, max(0.2, 0.9 err^(-1/6))) (err the ratio
to that bound), at most `max_step`; a piece ends exactly at its breakpoint (a last step up to 1 % longer,
or two equal steps instead of a sliver). Comparing an extrapolation of N with an interpolation,
the estimate also sees N oscillate at the modes' own frequencies (the couplings linear in the
vibration: the springs', dampers' and gyroscopic terms' change with the robot's motion), which
ETDRK4's quadrature integrates to first order only once |hλ| ≫ 1 and its embedded estimates do not
see (record below): the steps resolve the modes the motion couples to (extreme case 1's second mode
at |hλ| ≈ 1.8 where ETDRK4 stepped at 7.6).

Start of a piece: N jumps at a drive breakpoint, so the history never crosses one. A piece's first
HISTORY - 1 = 4 steps are ETDRK4's, a = E2 w + Q N(w), b = E2 w + Q N(a), c = E2 a + Q (2N(b) - N(w)),
w⁺ = E w + f1 N(w) + 2 f2 (N(a) + N(b)) + f3 N(c) (:func:`_coefficients`), each checked against the
exponential trapezoid rule through its ends, E w + h(φ1 - φ2) N(t) + h φ2 N(t + h) (local error O(h³)),
whose difference must not exceed `tol` times the scale (the rule before this one, record below), steps
h·min(4, max(0.2, 0.9 err^(-1/3))). The compiled stepper hands the last HISTORY rows to its next call,
and a :class:`Trunk`'s branch carries them, so neither changes a step. A tolerance of :data:`FIXED_GRID`
or more means no step rule: ETDRK4 throughout, on the largest steps (the planner's fixed grid, whose
arithmetic :mod:`rfemb.integrate._sensitivity` differentiates; on adaptive steps that derivative is
ETDRK4's on them, not the Adams steps', as inexact as the steps' own dependence on the parameters makes
it anyway).

Measured with ``benchmarks/step_rule.py --tols 1e-5 --sweep`` against the same method at 1e-10, as (evaluations,
worst relative error of the tip range, joint ranges and q_f at the stop), this rule | ETDRK4 with the trapezoid
rule on every step (the rule before), both at the default 1e-5: planar 356, 6.3e-8 | 918, 1.0e-6; spatial 911,
2.7e-7 | 3644, 2.8e-7; beam 100x stiffer 825, 1.2e-6 | 1822, 1.3e-5; 10x softer 251, 2.3e-7 | 678, 1.9e-6; the
strip 252, 1.6e-5 | 166, 8.4e-5; extreme case 1 1561, 2.8e-6 | 1523, 2.3e-5; extreme case 4 12742, 2.5e-8 |
28956, 1.3e-5; extreme case 5 10019, 2.4e-5 | 8696, 3.5e-4; the 200-case planar sweep within 2.8e-6 (1.26e-5) of
its converged reference in 46774 evaluations (71757). :data:`ADAMS_SHARE` = 50 is the share at which every row
is as accurate as under the rule before (the spatial case's joint range binds): this estimate is about the true
local error where ETDRK4's was 10-30x above it on a smooth forcing, so `step_tol` keeps its meaning (the
default; a plan's verification at 1e-6: the planned planar stop's 0.126 µm residual within 1.8e-4 of 1e-10 in
741 evaluations, ETDRK4 2.6e-4 in 3287; at the default 2.8e-3 in 570, ETDRK4 2.1e-3 in 1642: a residual 2000x
below its excitation is the one row where the default leaves a little more than before). Measured and not taken
(each with this share tuned to the same rows' accuracy): the predictor-evaluate-correct-evaluate form (N_p and
N(w_c) both evaluated, the stored remainder then exact at the state) takes 1.7-1.9x these evaluations for the
same errors, more than ETDRK4 on extreme cases 1 and 5 (1.7-1.9x), the strip (2.6x) and the sweep (1.27x); a
fourth-order pair (predictor through four values, corrector through three and N_p, error (19/270)(w_c - w_p) as
Milne's device) needs a 3x smaller share for the spatial case's accuracy; accepting the predictor (the corrector
as estimate only) leaves 1e-4 on the stiff beam. The eight written-out extreme cases of tests/test_extremes.py
stay within 6.1e-5 of ``tol=1e-9``. It controls the residual vibration, not the energy of stiff modes: an
undamped beam vibrating by 0.02 rad keeps its energy to 1e-6 over 1 s at ``tol=1e-6`` (13129 evaluations; ETDRK4
29620), by 0.3 rad at ``tol=1e-7`` (7.0e-7; ETDRK4 4.9e-7 at 1e-6 in 127990 evaluations): the dense output's
O(h³) between the steps dominates there (10-100x the error at the steps). Wall time, side by side with the rule
before: the planar case 4.5 -> 3.9 ms and the spatial case 21 -> 13 ms, but a short piece takes many more of
these steps (a sweep's 0.5 s braking 198 steps for 226 evaluations, ETDRK4 83 for 345) at about 9 µs a step,
the weights (:func:`rfemb.integrate._adams.adams_coefficients`) costing about an evaluation and a third of the
steps being retried (the sweep's 200 brakings 0.26 s under the rule before, 0.37 s under this one). So a batched
sweep integrates its braking pieces with ``multistep=False`` (:func:`integrate_piece`): the 200-case sweep 313 ms
and ``optimize planar --robust 10`` 1.02 s, where these steps everywhere gave 416 ms and 1.4 s. A cheaper weight
computation, a retuned growth or a share that does not bind the spatial case's joint range would let the short
pieces take these steps too.

Record of the rule before (ETDRK4 on every step, the trapezoid estimate above against `tol`, at 1e-5): the
estimate is an upper one (local extrapolation, as in Dormand-Prince), pessimistic for a smooth forcing, kept
because on the couplings linear in the vibration ETDRK4 is only first order once |hλ| ≫ 1, and an O(h⁴)
estimate from polynomial quadrature does not see it (stage c's defect plus a cubic through the previous step's
remainder, all without an extra evaluation: 3.3x fewer evaluations on the planar case, but 1.7e-3 instead of
1.3e-5 on a beam 100 times stiffer, whose first mode vibrates through 0.04 s steps, and two extreme cases
refused; adding a term for the vibration's coupling, with or without one more evaluation a step, either left
1e-4 or more on the stiff beams or took more evaluations than that rule; measured with
benchmarks/step_rule.py). Taking the coupling's resonant part into the exact part does not pay either
(step_rule.py, each row's worst error): with each mode's rate λ_k + J_kk at the step's middle (J = V⁻¹ [0;
∂N_v/∂δ] V at δ = 0, its diagonal by central differences along the eigenvectors at three Chebyshev times a
piece, interpolated) and that cubic estimate, the stiff beam leaves 1.0e-4 at 1e-5 instead of 1.7e-3 (that
rule 1.3e-5), but the planar case 1.7e-5 (1.0e-6; its J_kk is 4.5e-4 of the first mode's rate) and extreme
cases 1 and 5 4.0e-4 and 7.9e-3 (2.3e-5, 3.5e-4); at 3e-7, as accurate as that rule on every row but the stiff
beam's and the strip's state at the stop (4.6e-6 against 2.4e-6, 1.44e-6 against 1.34e-6), it takes 830
evaluations on the planar case (918) and 1254 on the stiff beam (1822), but 3914 on the spatial one (3644),
10906 on extreme case 5 (8728) and 674 on the strip (166), the diagonal's included. With that rule's estimate
the diagonal cuts the stiff beams' errors 4-6x at the same steps and leaves the other rows within 10 %; the
first-order error of ETDRK4 on the off-diagonal coupling never bound the step as an estimate term (applied as
a correction: 170x the spatial case's error). The cubic estimate on the modes with |hλ| ≤ 1 only (at tol/10),
the trapezoid one on the others: the planar case 658 evaluations at 2.0e-7, but the spatial one 1.1e-6 and extreme case
5 9.1e-4 (|hλ| ≤ 0.5, at tol/30: more evaluations on the planar case, rejected where the estimates switch).
(Rates that depend on the drives would also need their derivative in :mod:`rfemb.integrate._sensitivity`.)

After the stop the system is autonomous; its solution is taken as the exact solution of
the system linearised about the final static equilibrium,
δz(t) = V_c exp(Λ_c (t - t_stop)) V_c⁻¹ δz(t_stop), which errs by the square of the
residual deflection (relative ~1e-5 for the paper's cases), when that deviation stays
below :data:`MAX_LINEAR_DEFLECTION` (the equilibrium itself may sag by any amount);
otherwise the step rule's steps on about the equilibrium.

Assumptions checked (the caller falls back to the general Radau method when one fails,
and records why): drives are polynomial (`Braking`, `Locked`, `Piecewise`: one compiled
piece table, :func:`rfemb.integrate._free_dynamics.drive_table`); A is diagonalisable with a
well-conditioned eigenbasis; the deviation from the reference stays below the sanity bound
`max_deflection` (:data:`MAX_DEFLECTION`, measured from the reference, not from zero); the
step rule needs no step below 1e-9 of the piece and at most :data:`MAX_STEPS` steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np
from numba import njit

from rfemb.integrate._adams import HISTORY, adams_coefficients, adams_workspace
from rfemb.integrate._errors import ModalUnsupported
from rfemb.integrate._etd import phi123, steps_of
from rfemb.integrate._remainder import ModalSetup, ModalSplit, conjugate_pairs, make_remainder_workspace, remainder
from rfemb.integrate._stepper import PieceCounts

__all__ = [
    "integrate_piece",
    "Trunk",
    "trunk",
    "Steps",
    "StepControl",
    "LinearResponse",
    "ModalPiece",
    "linear_response",
]

MAX_DEFLECTION = 0.5
"""rad, largest SDE deviation |q_f - q_ref| from the split's reference accepted during the motion: a sanity bound
(the accuracy is the step rule's business); beyond it the modal coordinates of one split are not trusted."""
MAX_LINEAR_DEFLECTION = 0.01
"""rad, largest SDE deviation from the final equilibrium for the linear post-stop solution."""
TOLERANCE = 1e-5
"""Default local error tolerance of the step rule, relative to the free coordinates' scale (see the module
docstring)."""
MIN_SCALE = 1e-6
"""rad, the smallest scale of the free coordinates the tolerance is relative to."""
MAX_STEP = 0.1
"""s, default largest step."""
MAX_STEPS = 200_000
"""Most steps in one piece; a piece that needs more is refused (the step rule asks for too short steps)."""
_CHUNK = 256
"""Steps stored per call of the compiled stepper."""
FIXED_GRID = 1e30
"""A tolerance at or above which no step fails: every step is the largest one, and
ETDRK4's (a one-step method, whose arithmetic :mod:`rfemb.integrate._sensitivity` differentiates)."""
ADAMS_GROWTH = 2.0
"""Largest growth of the step from one exponential Adams step to the next."""
ADAMS_SHARE = 50.0
"""The exponential Adams steps hold their estimate to the tolerance divided by this: at the same tolerance every
row of benchmarks/step_rule.py is then as accurate as under the ETDRK4 rule before them, whose estimate overstated
its error 10-30x on a smooth forcing (module docstring), so `tol` keeps its meaning."""


class StepControl(NamedTuple):
    """The step rule's settings.

    Attributes:
      tol: rad, largest estimated local error of one step in the free coordinates (max norm bound).
      weights: (m,) max_i |V_iq| over the position rows of V: |Re(V e)_q| ≤ Σ_k weights_k |e_k|.
      max_step: s, largest step.
      min_step: s, smallest step (a shorter one is refused).
      max_deflection: rad, largest |q_f - q_ref| accepted.
      multistep: exponential Adams steps once a piece has HISTORY values (else ETDRK4 throughout).
    """

    tol: float
    weights: np.ndarray
    max_step: float
    min_step: float
    max_deflection: float
    multistep: bool


@njit(cache=True)
def _coefficients(lam, mirror, h, c):
    """Fill c (8, m) with ETDRK4's and the embedded estimate's weights of step h (s) for rates lam (m,).

    Rows: E = exp(hλ), E2 = exp(hλ/2), Q = h/2 φ1(hλ/2), f1 = h(φ1 - 3φ2 + 4φ3), f2 = h(φ2 - 2φ3),
    f3 = h(-φ2 + 4φ3) (Cox & Matthews 2002), g1 = h(φ1 - φ2), g2 = h φ2 (the exponential trapezoid rule).
    One exponential per mode (E = E2²), and a mode whose `mirror` (:class:`rfemb.integrate._remainder.ModalSplit`)
    is k ≥ 0 takes the conjugates of mode k's weights.
    """
    for k in range(lam.size):
        if mirror[k] >= 0:
            continue
        z = h * lam[k]
        half = np.exp(0.5 * z)
        full = half * half
        p1, p2, p3 = phi123(z, full)
        if abs(z) < 1.0:
            q1, _, _ = phi123(0.5 * z, half)
        else:  # φ1(z/2) = (e^{z/2} - 1)/(z/2), no cancellation for |z/2| ≥ 0.5
            q1 = (half - 1.0) / (0.5 * z)
        c[0, k] = full
        c[1, k] = half
        c[2, k] = 0.5 * h * q1
        c[3, k] = h * (p1 - 3.0 * p2 + 4.0 * p3)
        c[4, k] = h * (p2 - 2.0 * p3)
        c[5, k] = h * (4.0 * p3 - p2)
        c[6, k] = h * (p1 - p2)
        c[7, k] = h * p2
    for k in range(lam.size):
        if mirror[k] >= 0:
            for r in range(8):
                c[r, k] = c[r, mirror[k]].conjugate()


@njit(cache=True, inline="always")
def half_stage(c, k, x, n):
    """Mode k of ETDRK4's half-step stage from x with the remainder value n: e^{hλ/2} x + h/2 φ1(hλ/2) n (the
    stages a = (w, N(w)), b = (w, N(a)) and c = (a, 2N(b) - N(w)) of Cox & Matthews; c the rows of
    :func:`_coefficients`). Linear in (x, n): the same combination steps the sensitivities."""
    return c[1, k] * x + c[2, k] * n


@njit(cache=True, inline="always")
def full_step(c, k, w, nw, na, nb, nc):
    """Mode k of ETDRK4's step: e^{hλ} w + f1 N(w) + 2 f2 (N(a) + N(b)) + f3 N(c) (linear in its arguments)."""
    return c[0, k] * w + c[3, k] * nw + 2.0 * c[4, k] * (na + nb) + c[5, k] * nc


@njit(cache=True)
def _trapezoid_error(wn, w, Nw, Nn, c, weights):
    """rad, Σ_k weights_k |e_k| with e = ETDRK4's step wn (m,) minus the exponential trapezoid rule's
    E w + g1 N(t) + g2 N(t + h) (coefficient rows of :func:`_coefficients` in c): the O(h³) error of the
    lower-order rule, an upper estimate of ETDRK4's."""
    err = 0.0
    for i in range(w.size):
        e = wn[i] - (c[0, i] * w[i] + c[6, i] * Nw[i] + c[7, i] * Nn[i])
        err += weights[i] * abs(e)
    return err


@njit(cache=True)
def _etdrk4_step(split, t, h, piece, w, Nw, c, scratch, wn, Nn, ws):
    """ETDRK4's step h (s) from (t, w) with N(t, w) = Nw (coefficients c of :func:`_coefficients`): wn (m,) the
    state at t + h, Nn the remainder there; returns max|δ_q| there (rad). Four remainder evaluations."""
    a, b, Na, Nb, Nc = scratch
    for i in range(w.size):
        a[i] = half_stage(c, i, w[i], Nw[i])
    remainder(split, t + 0.5 * h, piece, a, Na, ws)
    for i in range(w.size):
        b[i] = half_stage(c, i, w[i], Na[i])
    remainder(split, t + 0.5 * h, piece, b, Nb, ws)
    for i in range(w.size):
        b[i] = half_stage(c, i, a[i], 2.0 * Nb[i] - Nw[i])
    remainder(split, t + h, piece, b, Nc, ws)
    for i in range(w.size):
        wn[i] = full_step(c, i, w[i], Nw[i], Na[i], Nb[i], Nc[i])
    return remainder(split, t + h, piece, wn, Nn, ws)


@njit(cache=True)
def _adams_step(split, t, h, piece, T, W, N, k, P, C, nodes, aws, wp, wn, Nn, ws):
    """The exponential Adams step h (s) from row k of T, W, N (its HISTORY - 1 predecessors in the same piece
    before it): the predictor wp, N at it (Nn, the one remainder evaluation), the corrector wn (all (m,));
    returns max|δ_q| at the predicted state (rad)."""
    t = T[k]
    for j in range(HISTORY):
        nodes[j] = (T[k - j] - t) / h
    adams_coefficients(split.lam, split.mirror, h, nodes, P, C, aws)
    for i in range(wp.size):
        acc = P[0, i] * W[k, i]
        for j in range(HISTORY):
            acc += P[1 + j, i] * N[k - j, i]
        wp[i] = acc
    dmax = remainder(split, t + h, piece, wp, Nn, ws)
    for i in range(wp.size):
        acc = P[0, i] * W[k, i] + C[0, i] * Nn[i]
        for j in range(HISTORY):
            acc += C[1 + j, i] * N[k - j, i]
        wn[i] = acc
    return dmax


@njit(cache=True)
def _adaptive(split, t1, h, start, fresh, control, T, W, N, H):
    """The step rule of the module docstring from row `start` of T, W, N toward t1; fills them up to their size.

    Args:
      split: the :class:`rfemb.integrate._remainder.ModalSplit`.
      t1: s, end of the piece (the drives' piece is the one containing the middle of [T[0], t1]).
      h: s, first step to try.
      start: the row holding the current time and state; rows before it are its predecessors in the same piece
        (at most HISTORY - 1 of them are read).
      fresh: N[start] is not given: evaluate it (else it is the run's stored remainder there).
      control: :class:`StepControl`.
      T: (R,) s, the times (in/out).
      W: (R, m) complex, the modal states there (in/out).
      N: (R, m) complex, the remainders there (in/out).
      H: (R,) s, output: the step the rule proposes after each accepted time (H[start] = h), before it is
        limited by control.max_step and by the end of the piece.

    Returns (status, last row filled, remainder evaluations, next step s): status 0 reached t1, 2 the arrays are
    full (continue from the last row), 1 the step fell below control.min_step, 3 the deflection left
    control.max_deflection (the last row is the state before the refused step).
    """
    m = W.shape[1]
    piece = 0.5 * (T[0] + t1)
    ws = make_remainder_workspace(split)
    c = np.empty((8, m), dtype=np.complex128)
    P = np.empty((HISTORY + 1, m), dtype=np.complex128)
    C = np.empty((HISTORY + 1, m), dtype=np.complex128)
    nodes = np.empty(HISTORY)
    aws = adams_workspace()
    scratch = (
        np.empty(m, dtype=np.complex128),
        np.empty(m, dtype=np.complex128),
        np.empty(m, dtype=np.complex128),
        np.empty(m, dtype=np.complex128),
        np.empty(m, dtype=np.complex128),
    )
    Nn = np.empty(m, dtype=np.complex128)
    wp = np.empty(m, dtype=np.complex128)
    wn = np.empty(m, dtype=np.complex128)
    k, t = start, T[start]
    evaluations = 0
    H[k] = h
    if fresh:
        dmax = remainder(split, t, piece, W[k], N[k], ws)
        evaluations = 1
        if dmax > control.max_deflection:
            return 3, k, evaluations, h
    last_h = -1.0
    while k < T.size - 1:
        left = t1 - t
        if left <= 1e-12 * max(1.0, abs(t1)):
            return 0, k, evaluations, h
        h = min(h, control.max_step)
        if 1.01 * h >= left:  # land on t1
            h = left
        elif 2.0 * h > left:  # two equal steps rather than a sliver
            h = 0.5 * left
        if control.multistep and k >= HISTORY - 1:
            dmax = _adams_step(split, t, h, piece, T, W, N, k, P, C, nodes, aws, wp, wn, Nn, ws)
            evaluations += 1
            err = 0.0
            for i in range(m):
                err += control.weights[i] * abs(wn[i] - wp[i])
            err *= ADAMS_SHARE / control.tol
            order, grow = 6.0, ADAMS_GROWTH
        else:
            if h != last_h:
                _coefficients(split.lam, split.mirror, h, c)
                last_h = h
            dmax = _etdrk4_step(split, t, h, piece, W[k], N[k], c, scratch, wn, Nn, ws)
            evaluations += 4
            err = _trapezoid_error(wn, W[k], N[k], Nn, c, control.weights) / control.tol
            order, grow = 3.0, 4.0
        if not np.isfinite(err):
            err = 1e300
        accepted = err <= 1.0 and dmax <= control.max_deflection
        if accepted:
            t = t + h if h != left else t1
            k += 1
            T[k], W[k], N[k] = t, wn, Nn
        elif dmax > control.max_deflection and err <= 1.0:
            return 3, k, evaluations, h
        factor = grow if err == 0.0 else min(grow, max(0.2, 0.9 * err ** (-1.0 / order)))
        h = h * factor
        if accepted:
            H[k] = h
        if h < control.min_step and t1 - t > 1e-12 * max(1.0, abs(t1)):
            return 1, k, evaluations, h
    return 2, k, evaluations, h


@dataclass(frozen=True, eq=False)
class ModalPiece:
    """Dense solution over one smooth piece [t0, t1] on the accepted steps T: callable t (M,) -> y (2nf, M).

    Within step k (length h): the linear part exactly, the remainder linear between its values at the
    step's ends (w = e^{λτ} w_k + τ φ1 N_k + τ² φ2 (N_{k+1} - N_k)/h), plus (τ/h)² times
    that formula's O(h³) miss of the step's value at its end, so the dense solution
    passes through every step value and is continuous across steps and pieces. Evaluated by a compiled kernel,
    the miss once per step, φ1 and φ2 by :func:`rfemb.integrate._etd.phi123`.

    Attributes:
      t0, t1: s, the piece.
      T: (steps + 1,) s, the accepted times (T[0] = t0, T[-1] = t1).
      lam: (m,) complex modal rates, 1/s.
      V: (m, m) complex eigenvectors.
      W: (steps + 1, m) complex modal states at the steps.
      N: (steps + 1, m) complex remainders there.
      z_ref: (2nf,) the split's reference state: y = z_ref + Re(V w).
    """

    t0: float
    t1: float
    T: np.ndarray
    lam: np.ndarray
    V: np.ndarray
    W: np.ndarray
    N: np.ndarray
    z_ref: np.ndarray

    def __call__(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k, tau, h = steps_of(t, self.T)
        y = np.empty((self.z_ref.size, t.size))
        _piece_dense(k, tau[:, 0], h[:, 0], self.lam, self.V, self.W, self.N, self.z_ref, y)
        return y


@njit(cache=True)
def _interpolant(lam, W, N, k, tau, h, out):
    """out (m,) complex: the step-k interpolant e^{λτ} W_k + τ φ1(λτ) N_k + τ² φ2(λτ) (N_{k+1} - N_k)/h at τ (s)."""
    for i in range(lam.size):
        z = lam[i] * tau
        e = np.exp(z)
        phi1, phi2, _ = phi123(z, e)
        slope = (N[k + 1, i] - N[k, i]) / h
        out[i] = e * W[k, i] + tau * phi1 * N[k, i] + tau * tau * phi2 * slope


@njit(cache=True)
def _piece_dense(k, tau, h, lam, V, W, N, z_ref, y):
    """Fill y (2nf, M) with :class:`ModalPiece`'s dense solution at M times, given by their step k (M,), time into
    it tau (M,) s and its length h (M,) s: at a step's end its stored value, elsewhere the interpolant, the step's miss
    (:class:`ModalPiece`) computed once per run of equal k (once per step for sorted times)."""
    m = lam.size
    w = np.empty(m, dtype=np.complex128)
    miss = np.empty(m, dtype=np.complex128)
    last = -1
    for j in range(k.size):
        if tau[j] == 0.0 or tau[j] == h[j]:  # a step's end: its stored value
            _real_map(V, W[k[j] + (tau[j] != 0.0)], z_ref, y, j)
            continue
        if k[j] != last:
            last = k[j]
            _interpolant(lam, W, N, last, h[j], h[j], miss)
            for i in range(m):
                miss[i] = W[last + 1, i] - miss[i]
        _interpolant(lam, W, N, k[j], tau[j], h[j], w)
        r = (tau[j] / h[j]) ** 2
        for i in range(m):
            w[i] += r * miss[i]
        _real_map(V, w, z_ref, y, j)


@njit(cache=True)
def _real_map(V, w, offset, y, j):
    """y[:, j] = offset + Re(V w): V (r, m) complex, w (m,) complex, offset (r,)."""
    for row in range(V.shape[0]):
        acc = 0.0
        for i in range(w.size):
            acc += V[row, i].real * w[i].real - V[row, i].imag * w[i].imag
        y[row, j] = offset[row] + acc


@dataclass(frozen=True, eq=False)
class LinearResponse:
    """Exact solution of the system linearised about an equilibrium z_eq, from t0.

    y(t) = z_eq + Re(V diag(exp(λ (t - t0))) c), callable t (M,) -> y (2nf, M).

    Attributes:
      t0: s, start.
      z_eq: (2nf,) the equilibrium (q_f, 0).
      lam: (2nf,) complex modal rates of the linearisation, 1/s.
      V: (2nf, 2nf) complex eigenvectors.
      c: (2nf,) complex modal amplitudes at t0.
      t1: s, end of validity: the solution is exact for every t ≥ t0 (default +inf).
    """

    t0: float
    z_eq: np.ndarray
    lam: np.ndarray
    V: np.ndarray
    c: np.ndarray
    t1: float = math.inf

    def __call__(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        lam, B = self._terms
        E = np.exp(np.outer(lam, t - self.t0))
        return (
            self.z_eq[:, None] + (B @ E).real
        )  # one complex product (the real and imaginary parts' views would be copied)

    @cached_property
    def _terms(self) -> tuple[np.ndarray, np.ndarray]:
        """(λ (p,), B (2nf, p)) with y = z_eq + Re(B exp(λ (t - t0))): B = V diag(c), of each conjugate pair of modes
        the one with Im λ > 0 doubled (the pair's sum is twice its real part, the state being real), when the modes
        pair up exactly (:func:`rfemb.integrate._remainder.conjugate_pairs`, as the eigensolver gives them)."""
        kept, weight, _ = conjugate_pairs(self.lam, self.V)
        return self.lam[kept], self.V[:, kept] * (self.c[kept] * weight)[None, :]

    def deflection_bound(self) -> float:
        """rad, an upper bound of |q_f(t) - q_eq| for all t ≥ t0: Σ_k |V_ik c_k| (decaying modes)."""
        nf = self.z_eq.size // 2
        return float(np.abs(self.V[:nf] * self.c[None, :]).sum(axis=1).max())


class Steps(NamedTuple):
    """The accepted steps of one run of the step rule (S steps, m modes).

    Attributes:
      T: (S + 1,) s, the accepted times.  W: (S + 1, m) complex, the modal states there.
      N: (S + 1, m) complex, the remainders there.  H: (S + 1,) s, the step proposed after each.
      scale: rad, the free coordinates' scale the tolerance was relative to.
      counts: :class:`rfemb.integrate._stepper.PieceCounts`.
    """

    T: np.ndarray
    W: np.ndarray
    N: np.ndarray
    H: np.ndarray
    scale: float
    counts: PieceCounts


def integrate_piece(
    system,
    setup: ModalSetup,
    t0: float,
    t1: float,
    z0: np.ndarray,
    max_step: float,
    *,
    tol: float = TOLERANCE,
    first_step: float | None = None,
    max_deflection: float = MAX_DEFLECTION,
    multistep: bool = True,
):
    """The step rule's steps over one smooth piece (a :class:`rfemb.integrate._stepper.PieceIntegrator`).

    Args:
      system: the :class:`rfemb.dynamics.PartitionedSystem`.
      setup: its :class:`rfemb.integrate._remainder.ModalSetup` (the split about its reference).
      t0, t1: s, the piece (no drive breakpoint inside).
      z0: (2nf,) free state (q_f, q'_f) at t0.
      max_step: s, largest step.
      tol: the step rule's tolerance, relative to max(|q_ref|, |q_f(t0)|, MIN_SCALE) (rad).
      first_step: s, the first step to try (default `max_step`; the rule shortens it if needed).
      max_deflection: rad, largest |q_f - q_ref| accepted.
      multistep: exponential Adams steps after the piece's first four (default); False: ETDRK4's rule throughout,
        the cheaper one on a short piece such as a braking (see the module docstring's wall times).

    Returns:
      (ModalPiece, z(t1) (2nf,), PieceCounts).

    Raises:
      ModalUnsupported: the step rule asked for a step below 1e-9 of the piece or for more than
        :data:`MAX_STEPS` steps, or the deflection left `max_deflection` (its time and state attached).
    """
    run = _steps(setup.split(system), setup, t0, t1, z0, max_step, tol, first_step, max_deflection, multistep=multistep)
    piece = ModalPiece(float(t0), float(t1), run.T, setup.lam, setup.V, run.W, run.N, setup.z_ref)
    return piece, setup.physical(run.W[-1]), run.counts


@dataclass(frozen=True, eq=False)
class Trunk:
    """One run of the step rule over a smooth piece, kept so that the states at many ends of the piece branch off it.

    The step rule's steps do not depend on the piece's end until the end is near (the step to land on it), so for
    every end τ up to the run's own end the run branches at the first accepted time whose next step would land on τ
    and continues from there on its own (same steps, same proposals, same scale, and the exponential Adams
    history of its last HISTORY rows): :meth:`states` gives :func:`integrate_piece`'s result from (t0, z0) to τ
    to the bit, at a fraction of the cost. Built by :func:`trunk`.

    Attributes:
      split: the :class:`rfemb.integrate._remainder.ModalSplit` stepped.  setup: its ModalSetup.
      run: the :class:`Steps` from t0 to the end.  max_step: s.  tol: the step rule's tolerance.
    """

    split: ModalSplit
    setup: ModalSetup
    run: Steps
    max_step: float
    tol: float

    @property
    def end(self) -> float:
        """s, the run's end: the latest end :meth:`states` branches to."""
        return float(self.run.T[-1])

    def states(self, times) -> tuple[np.ndarray, PieceCounts]:
        """((B, 2nf) the free states at the ends `times` (B,) s, each in (t0, :attr:`end`], PieceCounts of the
        branches' work). Raises ModalUnsupported as :func:`integrate_piece`."""
        times = np.asarray(times, dtype=float)
        run, setup = self.run, self.setup
        states = np.empty((times.size, setup.z_ref.size))
        first = np.minimum(run.H, self.max_step)
        evaluations = steps = 0
        for i, end in enumerate(times):
            k = int(np.flatnonzero(2.0 * first >= end - run.T)[0])  # the first step that sees the end
            rows = slice(max(0, k + 1 - HISTORY), k + 1)
            branch = _steps(
                self.split,
                setup,
                run.T[k],
                end,
                run.W[k],
                self.max_step,
                self.tol,
                run.H[k],
                MAX_DEFLECTION,
                run.scale,
                (run.T[rows], run.W[rows], run.N[rows]),
            )
            states[i] = setup.physical(branch.W[-1])
            evaluations, steps = evaluations + branch.counts.evaluations, steps + branch.counts.steps
        return states, PieceCounts(evaluations, steps)


def trunk(
    system, setup: ModalSetup, t0: float, z0: np.ndarray, end: float, max_step: float, *, tol: float = TOLERANCE
) -> Trunk:
    """The :class:`Trunk` of one smooth piece from (t0, z0) to `end` (s).

    Args:
      system: the :class:`rfemb.dynamics.PartitionedSystem`, its drives on one smooth piece from t0 to `end`.
      setup: its :class:`rfemb.integrate._remainder.ModalSetup`.
      t0: s, start.
      z0: (2nf,) free state at t0.
      end: s, > t0.
      max_step: s, largest step.
      tol: the step rule's tolerance.

    Raises:
      ModalUnsupported: as :func:`integrate_piece`.
    """
    split = setup.split(system)
    run = _steps(split, setup, t0, float(end), z0, max_step, tol, None, MAX_DEFLECTION)
    return Trunk(split, setup, run, float(max_step), float(tol))


def _steps(
    split, setup, t0, t1, start, max_step, tol, first_step, max_deflection, scale=None, history=None, multistep=True
) -> Steps:
    """The :class:`Steps` of the step rule on `split` (`setup`'s :class:`ModalSplit`) from t0 to t1 (s), from the
    free state `start` (2nf,) real or its modal coordinates (m,) complex (with `scale` given); `scale` (rad)
    default max(|q_ref|, |q_f(t0)|, MIN_SCALE). `history` (T, W, N): the rows of an earlier run of the same piece
    that end at t0 (a :class:`Trunk`'s branch: its remainders are the stored ones, its last HISTORY rows the
    exponential Adams steps' history); `multistep` as :func:`integrate_piece`. Raises ModalUnsupported as
    :func:`integrate_piece`."""
    nf = setup.z_ref.size // 2
    if scale is None:
        scale = max(np.abs(setup.z_ref[:nf]).max(), np.abs(start[:nf]).max(), MIN_SCALE)
    weights = np.abs(setup.V[:nf]).max(axis=0)
    control = StepControl(
        tol * scale, weights, max_step, 1e-9 * max(t1 - t0, 1e-3), max_deflection, bool(tol < FIXED_GRID and multistep)
    )
    h = max_step if first_step is None else min(first_step, max_step)
    fresh = history is None
    if fresh:
        w = start.copy() if np.iscomplexobj(start) else setup.modal(start)
        history = (np.array([float(t0)]), w[None, :], np.empty((1, w.size), dtype=np.complex128))
    parts, evaluations, steps = [], 0, 0
    while True:
        rows, m = history[1].shape
        T, H = np.empty(rows + _CHUNK), np.empty(rows + _CHUNK)
        W = np.empty((rows + _CHUNK, m), dtype=np.complex128)
        N = np.empty_like(W)
        T[:rows], W[:rows], N[:rows] = history
        status, last, count, h = _adaptive(split, float(t1), h, rows - 1, fresh, control, T, W, N, H)
        fresh = False
        parts.append((T[rows - 1 : last + 1], W[rows - 1 : last + 1], N[rows - 1 : last + 1], H[rows - 1 : last + 1]))
        evaluations, steps = evaluations + count, steps + last - (rows - 1)
        if status == 0:
            break
        if status != 2 or steps > MAX_STEPS:
            raise _refusal(status, T[last], setup.physical(W[last]), max_deflection)
        keep = max(0, last + 1 - HISTORY)
        history = (T[keep : last + 1], W[keep : last + 1], N[keep : last + 1])
    joined = [np.concatenate([parts[0][j]] + [p[j][1:] for p in parts[1:]]) for j in range(4)]
    return Steps(*joined, float(scale), PieceCounts(evaluations, steps))


def _refusal(status: int, t: float, z: np.ndarray, max_deflection: float) -> ModalUnsupported:
    """Why the stepper stopped at t (s) in state z (2nf,): status 1 (step too short), 2 (too many steps) or 3."""
    if status == 3:
        why = f"the deflection from the split's reference exceeds {max_deflection} rad"
    elif status == 1:
        why = "the step rule asked for a step below 1e-9 of the piece"
    else:
        why = f"the step rule needed more than {MAX_STEPS} steps in one piece"
    return ModalUnsupported(f"at t = {t:.6g} s {why}", t, z)


def linear_response(linear, z_eq: np.ndarray, t0: float, z0: np.ndarray) -> LinearResponse:
    """Exact linear solution about an equilibrium.

    Args:
      linear: the linearisation (:func:`rfemb.dynamics.linearize`): M, K, C (nf, nf).
      z_eq: (2nf,) the equilibrium (q_f, 0).
      t0: s, start.
      z0: (2nf,) free state at t0.
    """
    nf = linear.M.shape[0]
    Minv = np.linalg.inv(linear.M)
    A = np.block([[np.zeros((nf, nf)), np.eye(nf)], [-Minv @ linear.K, -Minv @ linear.C]])
    lam, V = np.linalg.eig(A)
    c = np.linalg.solve(V, (z0 - z_eq).astype(np.complex128))
    return LinearResponse(float(t0), z_eq, lam, V, c)
