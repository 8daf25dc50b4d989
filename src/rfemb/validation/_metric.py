"""The residual-vibration metric of a logged or predicted joint torque after a stop.

t_stop is the last sample with any commanded speed |dq_d| > 1e-6 rad/s
(:attr:`rfemb.io.RobotLog.t_stop`); the window is (t_stop + 0.1, t_stop + 5.1) s. Each
joint's torque minus its mean over the window is band-passed 1.5–6 Hz (4th-order
Butterworth, zero phase: ``scipy.signal.sosfiltfilt``); the RMS of the band-passed torque
over the window per joint, their norm over the joints is the residual, and the frequency
comes from the zero crossings of the most excited joint. Samples are put on a uniform
1 ms grid first (linear interpolation across the logs' few missed samples).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfemb._errors import ModelError

__all__ = ["TorqueResidual", "torque_residual", "band_passed", "fit_error", "WINDOW", "BAND", "GRID"]

WINDOW = (0.1, 5.1)
"""s after t_stop: the window of the metric."""
BAND = (1.5, 6.0)
"""Hz, the band-pass of the metric (4th-order Butterworth, zero phase)."""
GRID = 1e-3
"""s, the uniform sampling the filter runs on."""
QUIET = 1e-9
"""N·m: a record whose most excited joint's RMS is this small has no vibration, and no frequency (nan)."""


@dataclass(frozen=True)
class TorqueResidual:
    """The metric of one torque record (k joints).

    Attributes:
      residual: N·m, the norm over the joints of `rms`.
      rms: (k,) N·m, RMS of each joint's band-passed torque over the window.
      frequency: Hz, from the zero crossings of the most excited joint (nan with fewer than 3, or no vibration).
      joint: 0-based index of the most excited joint.
      window: (start, end) s.
    """

    residual: float
    rms: np.ndarray
    frequency: float
    joint: int
    window: tuple[float, float]


def band_passed(t, tau, t_stop: float) -> tuple[np.ndarray, np.ndarray]:
    """(times (M,) s, band-passed torques (M, k) N·m) on the uniform grid of the window.

    Args:
      t: (N,) s, increasing sample times.
      tau: (N, k) N·m, joint torques at those times.
      t_stop: s, the stop (the window starts :data:`WINDOW`[0] after it).
    """
    from scipy.signal import butter, sosfiltfilt

    t = np.asarray(t, dtype=float)
    tau = np.asarray(tau, dtype=float)
    lo, hi = t_stop + WINDOW[0], t_stop + WINDOW[1]
    if t.ndim != 1 or tau.shape[:1] != t.shape or tau.ndim != 2:
        raise ModelError(f"band_passed: expected t (N,) and tau (N, k), got {t.shape} and {tau.shape}")
    if t[0] > lo or t[-1] < hi:
        raise ModelError(
            f"the metric's window ({lo:g}, {hi:g}) s is not inside the record ({t[0]:g} to {t[-1]:g} s); "
            f"expected {WINDOW[1]:g} s of record after the stop at {t_stop:g} s"
        )
    grid = lo + GRID * np.arange(1, round((hi - lo) / GRID))  # inside the open window
    samples = np.column_stack([np.interp(grid, t, tau[:, j]) for j in range(tau.shape[1])])
    sos = butter(4, BAND, btype="bandpass", fs=1.0 / GRID, output="sos")
    return grid, sosfiltfilt(sos, samples - samples.mean(axis=0), axis=0)


def torque_residual(t, tau, t_stop: float) -> TorqueResidual:
    """The metric (module docstring) of torques tau (N, k) N·m sampled at t (N,) s."""
    grid, y = band_passed(t, tau, t_stop)
    rms = np.sqrt((y**2).mean(axis=0))
    joint = int(np.argmax(rms))
    if rms[joint] <= QUIET:
        return TorqueResidual(float(np.linalg.norm(rms)), rms, float("nan"), joint, (grid[0], grid[-1]))
    return TorqueResidual(
        float(np.linalg.norm(rms)), rms, _zero_crossing_frequency(grid, y[:, joint]), joint, (grid[0], grid[-1])
    )


def _zero_crossing_frequency(t: np.ndarray, y: np.ndarray) -> float:
    """Hz, half the number of crossing intervals per second between the first and last zero crossings."""
    s = np.flatnonzero(np.signbit(y[1:]) != np.signbit(y[:-1]))
    if s.size < 3:
        return float("nan")
    crossings = t[s] - y[s] * (t[s + 1] - t[s]) / (y[s + 1] - y[s])
    return float((crossings.size - 1) / (2.0 * (crossings[-1] - crossings[0])))


def fit_error(t, predicted, measured, t_stop: float) -> float | None:
    """Normalised RMS error of `predicted` against `measured` (N, k) over the free decay: the norm of the
    band-passed difference over the window divided by that of the band-passed measurement (0 is perfect);
    None where the band-passed measurement is zero (a log of a plan, with no torques measured)."""
    _, p = band_passed(t, predicted, t_stop)
    _, m = band_passed(t, measured, t_stop)
    scale = np.linalg.norm(m)
    return float(np.linalg.norm(p - m) / scale) if scale > 0.0 else None
