"""The measurement: how a robot's logged torque signal sees the joint torques a beam exerts.

A Franka's ``tau_ext_hat_filtered`` is a low-pass filtered estimate: against the joint torque
sensors' ``tau_J`` of the same logs it lags and rings with a smaller amplitude
(docs/validation.md). Its model here, applied to predicted torques so that they compare like
for like with the log:

    seen(t) = tau(t0) + g · L_T[tau - tau(t0)](t),

L_T the first-order low-pass of time constant T s (at rest at the first sample t0) and g a
gain on the change since the first sample. The model file's ``[measurement]`` table sets
them: ``filter_time_constant`` (s, default 0: no filter) and ``filter_gain`` (default 1).
:func:`rfemb.validation.fit_measurement` fits them to logs: tau_ext against tau_J.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfemb.analysis import Scenario
from rfemb.io._modelfile import MEASUREMENT, measurement_filter
from rfemb.io._schema import Section
from rfemb.validation._metric import GRID

__all__ = ["Measurement", "measurement_of", "low_pass"]


@dataclass(frozen=True)
class Measurement:
    """The logged signal's view of joint torques (module docstring).

    Attributes:
      time_constant: s, of the first-order low-pass (0: none).
      gain: of the change since the first sample.
      time_constant_ci, gain_ci: 95 % half-widths when fitted (nan otherwise).
      fit: normalised RMS residual of the fit (nan when not fitted).
    """

    time_constant: float = 0.0
    gain: float = 1.0
    time_constant_ci: float = float("nan")
    gain_ci: float = float("nan")
    fit: float = float("nan")

    def seen(self, t, tau) -> np.ndarray:
        """(N, k) N·m: torques tau (N, k) N·m at increasing times t (N,) s as the log's signal shows them."""
        t = np.asarray(t, dtype=float)
        tau = np.asarray(tau, dtype=float)
        change = tau - tau[0]
        if self.time_constant > 0.0:
            grid = t[0] + GRID * np.arange(int(np.ceil((t[-1] - t[0]) / GRID)) + 1)
            on_grid = np.column_stack([np.interp(grid, t, change[:, j]) for j in range(tau.shape[1])])
            filtered = low_pass(on_grid, self.time_constant)
            change = np.column_stack([np.interp(t, grid, filtered[:, j]) for j in range(tau.shape[1])])
        return tau[0] + self.gain * change

    def document(self) -> dict:
        """The model file's ``[measurement]`` table of this measurement."""
        return {"filter_time_constant": float(self.time_constant), "filter_gain": float(self.gain)}


def low_pass(x: np.ndarray, time_constant: float) -> np.ndarray:
    """(M, k): the first-order low-pass of time constant `time_constant` s of x (M, k) on the uniform
    :data:`GRID`, in steady state at the first sample (each step driven by the mean of its end samples: no
    half-step lag)."""
    from scipy.signal import lfilter

    a = 1.0 - np.exp(-GRID / time_constant)
    return lfilter([0.5 * a, 0.5 * a], [1.0, a - 1.0], x, axis=0, zi=(1.0 - 0.5 * a) * x[:1])[0]


def measurement_of(scenario: Scenario) -> Measurement:
    """The :class:`Measurement` of `scenario`'s model file (its ``[measurement]`` table; none: no filter)."""
    table = scenario.parameters.get("model", {}).get("measurement")
    if table is None:
        return Measurement()
    return Measurement(*measurement_filter(Section(table, scenario.source, "measurement", MEASUREMENT)))
