"""A motion to show: joint coordinates on the display grid, driving torques, phases, residual.

From a fresh simulation (:func:`simulate_motion`, the live viewer's path), a
:class:`rfemb.integrate.SimulationResult` or a stored result file
(:class:`rfemb.io.StoredResult`): both carry samples ``t, q, driving_torques``; the display
keeps one sample every :data:`DISPLAY_DT`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis import Scenario
from rfemb.dynamics._frames import frame_positions

__all__ = ["Motion", "motion_of", "simulate_motion", "DISPLAY_DT", "PHASES"]

DISPLAY_DT = 0.01
"""s between the samples the viewer shows (100 per second of motion)."""

PHASES = ("A", "B", "C")
"""The motion's phases: A before the stop begins (t < t_bo), B stopping, C after the stop (t > t_bf)."""


@dataclass(frozen=True, eq=False)
class Motion:
    """A motion on the display grid: N samples, n joints, k driven joints.

    Attributes:
      t: (N,) s.  q: (N, n) rad (m).
      torques: (N, k) N·m (N), the driving torques.  torque_names: (k,) the driven joints' names.
      tip_deflection: (N,) m, the tip's vertical coordinate minus that of the rigid beam (all SDE
        angles zero) at the same robot pose.
      t_brake, t_stop: s, start and end of phase B.  window: (t0, t1) s, the residual's window.
      residual: m, peak-to-peak of the tip's vertical coordinate over `window` (None when the
        motion ends before the window closes).
      braking_time: Δt_b, s, or None for drives without the paper's braking profile.
    """

    t: np.ndarray
    q: np.ndarray
    torques: np.ndarray
    torque_names: tuple[str, ...]
    tip_deflection: np.ndarray
    t_brake: float
    t_stop: float
    window: tuple[float, float]
    residual: float | None
    braking_time: float | None

    def phase(self, t: float) -> str:
        """The phase ("A", "B" or "C") at time t, s."""
        return PHASES[int(t >= self.t_brake) + int(t > self.t_stop)]

    def index(self, t: float) -> int:
        """The display sample nearest to time t, s."""
        return int(np.clip(np.searchsorted(self.t, t - 0.5 * DISPLAY_DT), 0, self.t.size - 1))


def simulate_motion(scenario: Scenario, **options) -> Motion:
    """Simulate `scenario` (samples every :data:`DISPLAY_DT`; `options` go to
    :meth:`Scenario.simulate`) and return its :class:`Motion`."""
    result = scenario.simulate(sample_dt=DISPLAY_DT, **options)
    return motion_of(scenario, result)


def motion_of(scenario: Scenario, result) -> Motion:
    """The :class:`Motion` of a simulation result or stored result of `scenario`'s model
    (ModelError when the result's joints do not match the model)."""
    model = scenario.model
    q_all = np.asarray(result.q, dtype=float)
    if q_all.ndim != 2 or q_all.shape[1] != model.n:
        raise ModelError(
            f"the result has {q_all.shape[-1]} joint coordinates; the model {scenario.name!r} has {model.n}"
        )
    t_all = np.asarray(result.t, dtype=float)
    keep = _display_samples(t_all)
    q = q_all[keep]
    rigid = q.copy()
    if scenario.beam is not None:
        rigid[:, scenario.beam.sde_joints.ravel()] = 0.0
    tips = frame_positions(model, np.stack([q, rigid]), [scenario.tip_frame])[..., 0, scenario.vertical]
    deflection = tips[0] - tips[1]
    driven = np.asarray(result.driven, dtype=int)
    return Motion(
        t=t_all[keep],
        q=q,
        torques=np.asarray(result.driving_torques, dtype=float)[keep],
        torque_names=tuple(model.names[j] for j in driven),
        tip_deflection=deflection,
        t_brake=float(scenario.t_brake),
        t_stop=float(scenario.t_stop),
        window=scenario.window,
        residual=_residual(scenario, result, t_all, q_all),
        braking_time=scenario.braking_time,
    )


def _display_samples(t: np.ndarray) -> np.ndarray:
    """Indices of the samples nearest to a grid of spacing :data:`DISPLAY_DT` over t (N,) s."""
    grid = np.arange(t[0], t[-1] + 0.5 * DISPLAY_DT, DISPLAY_DT)
    return np.unique(np.clip(np.searchsorted(t, grid - 1e-9), 0, t.size - 1))


def _residual(scenario: Scenario, result, t: np.ndarray, q: np.ndarray) -> float | None:
    """m: the scenario's residual (exact for a simulation result; from the samples of a stored one)."""
    lo, hi = scenario.window
    if t[-1] < hi - 1e-9:
        return None
    if hasattr(result, "dense"):
        return scenario.residual(result).tip_range
    inside = (t >= lo) & (t <= hi)
    return float(np.ptp(frame_positions(scenario.model, q[inside], [scenario.tip_frame])[:, 0, scenario.vertical]))
