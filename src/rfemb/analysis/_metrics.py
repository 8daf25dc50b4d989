"""Residual vibration after the stop, measured on the continuous solution (DESIGN §3)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis._modes import frame_jacobian
from rfemb.analysis._peaks import _parabola, motion_peaks, refined_maxima, sample_times
from rfemb.analysis._sampled import dense_pieces, piece_coordinates
from rfemb.dynamics import initial_equilibrium
from rfemb.dynamics._frames import frame_positions, poses
from rfemb.integrate import SimulationResult
from rfemb.integrate._modal import LinearResponse

__all__ = [
    "ResidualVibration",
    "residual_vibration",
    "observation_rows",
    "modal_ranges",
    "VibrationReport",
    "vibration_report",
    "peak_driving_torques",
    "beam_axis",
    "decay_rate",
    "warm_up",
]

SAMPLE_DT = 1e-4
"""s, spacing of the dense-output samples of :func:`residual_vibration` off the exact linear tail (DESIGN §3:
1e-4 s or finer)."""

REPORT_DT = 1e-3
"""s, spacing of the samples of :func:`vibration_report` in the window: they locate its extrema, which are then
refined on the continuous solution (:func:`rfemb.analysis._peaks.refined_maxima`), and give the RMS by the trapezoid
rule. Against 0.02 ms samples of the planar and spatial cases: the RMS within 8e-6 relative (the samples' plain
standard deviation every 5e-4 s, as before, missed by up to 6e-5), joint 4's range equal to the exact one on the
modal sum to 6e-15 (before: 2.2e-6), the tip's displacement range within 1.4e-6 (its minimum, near zero, is a cusp
of |tip - tip_eq|; before: 1.5e-3)."""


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


def residual_vibration(
    result: SimulationResult,
    window: tuple[float, float],
    *,
    frame: str = "tip",
    vertical: int = 2,
    joints=(),
    dt: float = SAMPLE_DT,
) -> ResidualVibration:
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
        positions = frame_positions(result.model, q, [frame])[:, 0]
        tip_range, tip_final = float(np.ptp(positions[:, vertical])), positions[-1]
        joint_range = {int(j): float(np.ptp(q[:, j])) for j in joints}
    return ResidualVibration(window=(lo, hi), tip_range=tip_range, joint_range=joint_range, tip_final=tip_final)


def observation_rows(model, q_eq: np.ndarray, free: np.ndarray, frame: str, vertical: int, joints) -> np.ndarray:
    """Linear map (1 + k, 2nf) from a free-state deviation to (tip vertical, joint coordinates).

    The tip row is the frame's vertical Jacobian at the equilibrium `q_eq` (n,)
    (:func:`rfemb.analysis._modes.frame_jacobian`); the neglected second-order term is ~θ_eq·δθ
    relative (~1e-5 for the paper's cases).
    """
    nf = free.size
    rows = np.zeros((1 + len(joints), 2 * nf))
    rows[0, :nf] = frame_jacobian(model, q_eq, free, frame)[vertical]
    index = {int(j): k for k, j in enumerate(free)}
    for r, j in enumerate(joints, start=1):
        if int(j) not in index:
            raise ModelError(f"joint {int(j) + 1} is driven; residual ranges are for free joints")
        rows[r, index[int(j)]] = 1.0
    return rows


def _samples_until_bounded(amplitudes, lam, tau, block: int = 128):
    """(τ (S',), highs (R, S'), lows (R, S')): the signals Re Σ_k a_rk exp(λ_k τ) at the first S' ≤ S times of tau
    (S,), sampled in blocks; a signal is no longer sampled after the block whose end's envelope bound
    Σ_k |a_rk| exp(Re λ_k τ) lies within its sampled range (only when every Re λ_k ≤ 0, so that the bound holds for
    all later times): its later entries are -inf in highs and +inf in lows; S' ends with the last block sampled."""
    R = amplitudes.shape[0]
    decaying = bool(np.all(lam.real <= 0.0))
    size = np.abs(amplitudes)  # (R, m)
    highs, lows = np.full((R, tau.size), -np.inf), np.full((R, tau.size), np.inf)
    top, bottom = np.full(R, -np.inf), np.full(R, np.inf)
    active, stop = np.arange(R), 0
    for start in range(0, tau.size, block):
        stop = min(start + block, tau.size)
        part = (amplitudes[active] @ np.exp(np.outer(lam, tau[start:stop]))).real
        highs[active, start:stop], lows[active, start:stop] = part, part
        top[active], bottom[active] = (
            np.maximum(top[active], part.max(axis=1)),
            np.minimum(bottom[active], part.min(axis=1)),
        )
        if decaying:
            envelope = size[active] @ np.exp(lam.real * tau[stop - 1])
            active = active[(envelope > top[active]) | (-envelope < bottom[active])]
            if active.size == 0:
                break
    return tau[:stop], highs[:, :stop], lows[:, :stop]


def modal_ranges(
    amplitudes: np.ndarray, lam: np.ndarray, tau0: float, tau1: float, *, coarse: float = 5e-4, candidates: int = 4
) -> np.ndarray:
    """Exact peak-to-peak of signals s_r(τ) = Re Σ_k a_rk exp(λ_k τ) over [tau0, tau1].

    The signals are sampled every `coarse` s; the best `candidates` sampled maxima and
    minima of each are refined by Newton steps on s'(τ) = 0 (s' and s'' are analytic),
    and the window ends are candidates too, so the extrema are located exactly.

    Sampling of a signal stops early once its envelope bound Σ_k |a_rk| exp(Re λ_k τ) lies inside
    the extremes already sampled (every mode decaying): nothing later can exceed them.

    Args:
      amplitudes: (R, m) complex modal amplitudes.  lam: (m,) complex modal rates.
    Returns:
      (R,) peak-to-peak values.
    """
    if amplitudes.shape[0] == 0:
        return np.empty(0)
    tau = sample_times(tau0, tau1, coarse)
    size = np.abs(amplitudes).max(axis=0) * np.exp(lam.real * tau0)
    alive = size > 1e-15 * size.max()  # modes already decayed below round-off contribute nothing
    amplitudes, lam = amplitudes[:, alive], lam[alive]
    tau, highs, lows = _samples_until_bounded(amplitudes, lam, tau)
    spans = np.empty(amplitudes.shape[0])
    for sign, store in ((1.0, "max"), (-1.0, "min")):
        values = highs if sign > 0 else -lows
        best = np.argpartition(values, -candidates, axis=1)[:, -candidates:]  # (R, c) largest samples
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
    q_eq, q_final = _coordinates(result)(np.array([response.t0, window[1]]))
    q_eq[free] = response.z_eq[: free.size]
    rows = observation_rows(result.model, q_eq, free, frame, vertical, joints)
    amplitudes = (rows @ response.V) * response.c[None, :]
    spans = modal_ranges(amplitudes, response.lam, window[0] - response.t0, window[1] - response.t0)
    tip_final = frame_positions(result.model, q_final, [frame])[0]
    return float(spans[0]), {int(j): float(spans[r]) for r, j in enumerate(joints, start=1)}, tip_final


@dataclass(frozen=True)
class VibrationReport:
    """Residual vibration in a window after the stop, and peak loads over the whole motion.

    Window quantities, from the continuous solution sampled every `dt`, extrema refined on it and RMS by the
    trapezoid rule (:data:`REPORT_DT`; DESIGN §3):
      window: (t0, t1) s.  tip_equilibrium: (3,) m, the tip at the static equilibrium of
        the pose at t1 (the final pose once the robot has stopped).
      tip_ptp, tip_rms: (3,) m, peak-to-peak and RMS about the window mean of tip x, y, z.
      displacement_ptp, displacement_rms, displacement_max: m, the same and the maximum for
        the magnitude d(t) = |tip(t) - tip_equilibrium|.
      joint_ptp, joint_rms: joint index (0-based) -> rad, for the chosen SDE coordinates.
      decay_rate: 1/s, σ of the envelope a·exp(-σ (t - t0)) fitted to the successive peaks
        of d(t) (:func:`decay_rate`; nan with fewer than 3 peaks).
      decay_amplitude: m, that envelope at t0.  decay_peaks: number of peaks fitted.
    Whole motion (the continuous maxima on every piece, one-sided limits at its ends included, located on samples
    fitted to the modes and refined: :mod:`rfemb.analysis._peaks`; :func:`peak_driving_torques`):
      peak_torques: (k,) N·m (N if prismatic), max |Q_d| of each driven joint.
      peak_torque_times: (k,) s.
      peak_bending_moment: N·m, max over time of the gripper torque's component across the
        beam axis, |a × τ| (τ about the gripper joint, world frame; a from :func:`beam_axis`);
        nan when no gripper is given.  peak_bending_time: s.
      peak_gripper_force, peak_gripper_torque: N, N·m, max over time of the magnitudes of the gripper joint's
        interaction force and torque (Eq. 5); nan when no gripper is given.
    """

    window: tuple[float, float]
    tip_equilibrium: np.ndarray
    tip_ptp: np.ndarray
    tip_rms: np.ndarray
    displacement_ptp: float
    displacement_rms: float
    displacement_max: float
    joint_ptp: dict
    joint_rms: dict
    decay_rate: float
    decay_amplitude: float
    decay_peaks: int
    peak_torques: np.ndarray
    peak_torque_times: np.ndarray
    peak_bending_moment: float
    peak_bending_time: float
    peak_gripper_force: float = math.nan
    peak_gripper_torque: float = math.nan


def vibration_report(
    result: SimulationResult,
    window: tuple[float, float],
    *,
    frame: str = "tip",
    joints=(),
    gripper: int | None = None,
    dt: float = REPORT_DT,
) -> VibrationReport:
    """Residual vibration statistics over `window` and peak driving / gripper loads.

    Args:
      window: (t0, t1) s inside the simulated span, e.g. ``Scenario.window``.
      frame: the tip frame.  joints: free joint indices (0-based) to report.
      gripper: joint index holding the beam (``Scenario.gripper_joint``); its loads must
        have been recorded (`loads_at`). None skips the bending moment and the gripper loads.
      dt: s, sample spacing in the window (:data:`REPORT_DT`): it must resolve the vibration (the extrema are
        refined on the continuous solution, the RMS by the trapezoid rule is exact to O(dt²)).
    """
    lo, hi = (float(w) for w in window)
    t_lo, t_hi = result.t_span
    if not (t_lo <= lo < hi <= t_hi + 1e-12):
        raise ModelError(f"window {window} must be an interval inside the simulated span [{t_lo}, {t_hi}] s")
    free = {int(j) for j in result.free}
    for j in joints:
        if int(j) not in free:
            raise ModelError(f"joint {int(j) + 1} is driven; residual statistics are for free joints")
    if gripper is not None and gripper not in result.loads_at:
        raise ModelError(f"the loads of joint {gripper + 1} were not recorded (simulate with loads_at)")
    t = sample_times(lo, min(hi, t_hi), dt)
    coordinates = _coordinates(result)
    q = coordinates(t)
    q_eq = q[-1].copy()
    q_eq[result.free] = initial_equilibrium(result.system, t[-1])
    tip_eq = frame_positions(result.model, q_eq, [frame])[0]
    joints = [int(j) for j in joints]
    signals = _window_signals(result.model, coordinates, frame, joints, tip_eq)
    values = signals(q)  # (N, 4 + J): tip x, y, z, d = |tip - tip_eq|, joints
    both = np.hstack([values, -values])
    extremes, _ = refined_maxima([(t, np.zeros(t.size, dtype=int), both, None)], lambda x, _: signals(x, both=True))
    high, low = extremes[: values.shape[1]], -extremes[values.shape[1] :]
    rms = _trapezoid_rms(values)
    sigma, amplitude, count = decay_rate(t, values[:, :3] - tip_eq)
    motion = _motion_peaks(result, gripper, frame)
    return VibrationReport(
        window=(lo, hi),
        tip_equilibrium=tip_eq,
        tip_ptp=high[:3] - low[:3],
        tip_rms=rms[:3],
        displacement_ptp=float(high[3] - low[3]),
        displacement_rms=float(rms[3]),
        displacement_max=float(high[3]),
        joint_ptp={j: float(high[4 + c] - low[4 + c]) for c, j in enumerate(joints)},
        joint_rms={j: float(rms[4 + c]) for c, j in enumerate(joints)},
        decay_rate=sigma,
        decay_amplitude=amplitude,
        decay_peaks=count,
        **motion,
    )


def _coordinates(result: SimulationResult):
    """times (N,) s -> (N, n) joint coordinates of the continuous solution: one compiled call on a modal result
    (:func:`rfemb.analysis._sampled.piece_coordinates`), else :meth:`SimulationResult.state`."""
    pieces = dense_pieces(result)
    if pieces is None:
        return lambda t: result.state(t)[0]

    def coordinates(t: np.ndarray) -> np.ndarray:
        q = np.empty((t.size, result.model.n))
        piece_coordinates(result._problem, pieces, t, result._piece_of(t), q)
        return q

    return coordinates


def _window_signals(model, coordinates, frame: str, joints: list, tip_eq: np.ndarray):
    """The window's signals: (q (N, n) or times (N,) s, both) -> (N, 4 + J) tip x, y, z (m), d = |tip - tip_eq| (m)
    and the joints' coordinates; from joint coordinates, or at times (`both`: the signals and their negatives, the
    coordinates from `coordinates`, :func:`_coordinates`)."""

    def signals(x: np.ndarray, both: bool = False) -> np.ndarray:
        q = coordinates(x) if both else x
        tip = frame_positions(model, q, [frame])[:, 0]
        d = np.sqrt(((tip - tip_eq) ** 2).sum(axis=1))
        out = np.column_stack([tip, d, q[:, joints]])
        return np.hstack([out, -out]) if both else out

    return signals


def _trapezoid_rms(x: np.ndarray) -> np.ndarray:
    """(c,) RMS about the mean of signals sampled equally spaced, x (N, c), both by the trapezoid rule (the
    continuous RMS to O(h²), where the samples' plain standard deviation errs by O(h/T))."""
    w = np.full(x.shape[0], 1.0)
    w[0] = w[-1] = 0.5
    w /= w.sum()
    mean = w @ x
    return np.sqrt(np.maximum(w @ (x - mean) ** 2, 0.0))


def decay_rate(t: np.ndarray, deviation: np.ndarray) -> tuple[float, float, int]:
    """Exponential decay of a vibration from the successive peaks of its magnitude.

    d(t) = |deviation(t)| peaks twice per period of the dominant mode: once between each
    pair of successive zero crossings of the principal coordinate (the projection on the
    deviation's main direction), where the largest sample is taken (so ripples of higher
    modes are not counted) and refined by the parabola through it and its neighbours, and
    log d_peak = log a - σ (t - t0) is fitted by least squares.

    Args:
      t: (N,) s, equally spaced.  deviation: (N, r) a vector signal about its equilibrium.
    Returns:
      (σ 1/s, a, number of peaks); σ and a are nan when fewer than 3 peaks are found.
    """
    d = np.linalg.norm(deviation, axis=1)
    direction = np.linalg.svd(deviation, full_matrices=False)[2][0]
    crossings = np.flatnonzero(np.diff(np.signbit(deviation @ direction)))
    if crossings.size < 3:
        return math.nan, math.nan, 0
    starts = crossings[:-1] + 1  # half-period h spans samples starts[h] .. crossings[h + 1]
    highest = np.maximum.reduceat(d[: crossings[-1] + 1], starts)
    span = np.arange(starts[0], crossings[-1] + 1)
    half = np.searchsorted(crossings, span, side="left") - 1  # the half-period of each sample of the spans
    top = np.flatnonzero(d[span] == highest[half])
    peaks = span[top[np.unique(half[top], return_index=True)[1]]]  # the first sample of each maximum
    peaks = peaks[d[peaks] > 0]
    if peaks.size < 3:
        return math.nan, math.nan, int(peaks.size)
    three = np.stack([peaks - 1, peaks, peaks + 1])  # every peak lies strictly inside: between two crossings
    times, value = _parabola(t[three], d[three], t[peaks - 1], t[peaks + 1])
    x, y = times - t[0], np.log(value)
    dx = x - x.mean()
    slope = (dx @ (y - y.mean())) / (dx @ dx)  # least squares of log d_peak = log a - σ x
    return float(-slope), float(math.exp(y.mean() - slope * x.mean())), int(peaks.size)


def peak_driving_torques(result: SimulationResult) -> tuple[np.ndarray, np.ndarray]:
    """Max |Q_d| (k,) N·m (N) of each driven joint over the whole motion, and when (k,) s.

    The continuous maxima on every piece, including both one-sided limits at its ends (q''_d jumps there, and so
    do the torques), located on samples fitted to the modes and refined (:mod:`rfemb.analysis._peaks`).
    """
    peaks = _motion_peaks(result, None, None)
    return peaks["peak_torques"], peaks["peak_torque_times"]


def beam_axis(model, gripper: int, frame: str) -> np.ndarray:
    """(3,) unit beam direction in the gripper body's frame.

    The beam is straight at q = 0, where every body frame is parallel to the base: the
    direction from the first joint beyond the gripper (the first SDE) to the tip frame.
    """
    beyond = np.flatnonzero(model.ancestors[:, gripper])
    beyond = beyond[beyond != gripper]
    if beyond.size == 0:
        raise ModelError(f"joint {gripper + 1} holds no beam: no joint beyond it")
    zero = np.zeros(model.n)
    start = poses(model, zero, [beyond.min()], np.zeros((1, 3)))[0][0]  # that joint's location
    d = frame_positions(model, zero, [frame])[0] - start
    return d / np.linalg.norm(d)


def _motion_peaks(result: SimulationResult, gripper: int | None, frame: str | None) -> dict:
    """The whole-motion fields of :class:`VibrationReport` (the gripper's nan when `gripper` is None), the
    continuous maxima located and refined by :func:`rfemb.analysis._peaks.motion_peaks`."""
    axis = None if gripper is None else beam_axis(result.model, gripper, frame)
    values, times = motion_peaks(result, gripper, axis)
    k = result.driven.size
    out = {"peak_torques": values[:k], "peak_torque_times": times[:k]}
    if gripper is None:
        return out | dict.fromkeys(("peak_bending_moment", "peak_bending_time"), math.nan)
    return out | {
        "peak_bending_moment": float(values[k]),
        "peak_bending_time": float(times[k]),
        "peak_gripper_force": float(values[k + 1]),
        "peak_gripper_torque": float(values[k + 2]),
    }


def warm_up() -> None:
    """Load (on the very first run, compile) the report's compiled kernels, as :func:`rfemb.integrate.warm_up` does
    the integrator's, so that timings taken after it exclude Numba's one-time work: :func:`vibration_report` of the
    warm-up model (:func:`rfemb.integrate._simulate.warm_up_model`, a braked joint carrying a beam) after its stop."""
    from rfemb.integrate import simulate
    from rfemb.integrate._simulate import warm_up_model
    from rfemb.model import Braking

    result = simulate(warm_up_model(), {0: Braking(0.1, 0.05, 0.05)}, 0.5, loads_at=(0,))
    vibration_report(result, (0.2, 0.5), joints=(1,), gripper=0)
