"""Replay of a robot log: the beam under the logged motion, and the joint torques it exerts.

The robot joints of the scenario (its first k driven joints in model order, k = the log's
joints) follow the log (:func:`rfemb.io.log_drives`); every other drive is kept (a locked
clamp). The beam starts from its static equilibrium at the first sample.

The torques the beam exerts on the robot are the driving torques of the robot joints in the
model with every body outside the beam massless (the robot's own inertia is the
controller's business): Q_d = M_df q''_f + F_d over the beam's bodies. The sign is that of
the Franka's ``tau_ext_hat_filtered``: the torque the joints add to carry the load (positive
Q_d), static part included, then as the log's signal sees them (the model file's ``[measurement]``:
:class:`rfemb.validation.Measurement`, the estimate's filter). This needs the beam on a body of its own,
e.g. a locked clamp joint as in ``panda-strip.toml``: a body shared with a robot link would count the link.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis import Scenario
from rfemb.dynamics import PartitionedSystem, linearize
from rfemb.dynamics._frames import poses
from rfemb.integrate import ModalNotApplicable, SimulationResult, simulate
from rfemb.integrate._free_dynamics import empty_samples, free_problem, sample_partitioned
from rfemb.integrate._modal import linear_response
from rfemb.io import RobotLog, log_drives
from rfemb.model import Model
from rfemb.validation._measurement import Measurement, measurement_of
from rfemb.validation._metric import TorqueResidual, fit_error, torque_residual

__all__ = ["Replay", "replay", "robot_joints", "beam_only", "metric_stop"]


@dataclass(frozen=True, eq=False)
class Replay:
    """A log replayed on a model (N log samples, k robot joints).

    Attributes:
      log: the :class:`rfemb.io.RobotLog`.
      t: (N,) s, the log's time base.
      predicted: (N, k) N·m, the external joint torques the beam exerts, static part included, as the log's
        signal sees them (`measurement`).
      torques: (N, k) N·m, the same torques unfiltered.
      measurement: the :class:`rfemb.validation.Measurement` applied.
      measured: (N, k) N·m, the log's ``tau_ext_hat_filtered``.
      tip_deflection: (N,) m, the tip's displacement from where a rigid beam's tip would be,
        along the first bending direction (positive for positive SDE angles).
      results: the :class:`rfemb.integrate.SimulationResult` of the motion and of the free ringing after it
        (none for the free ringing solved linearly).
      t_stop: s, the metric's stop (:func:`metric_stop`).
      wall_time: s, simulating and sampling (reading the log excluded).
    """

    log: RobotLog
    t: np.ndarray
    predicted: np.ndarray
    torques: np.ndarray
    measurement: Measurement
    measured: np.ndarray
    tip_deflection: np.ndarray
    results: tuple
    t_stop: float
    wall_time: float

    def residuals(self) -> tuple[TorqueResidual, TorqueResidual]:
        """(measured, predicted) :func:`rfemb.validation.torque_residual` after :attr:`t_stop`."""
        return (
            torque_residual(self.t, self.measured, self.t_stop),
            torque_residual(self.t, self.predicted, self.t_stop),
        )

    def fit(self) -> float | None:
        """:func:`rfemb.validation.fit_error` of the prediction over the free decay (None without measured torques)."""
        return fit_error(self.t, self.predicted, self.measured, self.t_stop)


def metric_stop(log: RobotLog) -> float:
    """s, the stop the metric's window follows: the log's t_stop; for a log without commanded
    motion (an impulse test) the sample where tau_ext is farthest from its median (the strike)."""
    if log.t_stop is not None:
        return log.t_stop
    deviation = np.linalg.norm(log.tau_ext - np.median(log.tau_ext, axis=0), axis=1)
    return float(log.t[int(np.argmax(deviation))])


def robot_joints(model: Model, drives: dict, k: int) -> list[int]:
    """The k joints a log drives: the model's first k driven joints in model order (all revolute)."""
    driven = sorted(drives)
    if len(driven) < k:
        raise ModelError(
            f"the log has {k} joints but the model drives only {len(driven)}; expected ≥ {k} driven joints"
        )
    joints = driven[:k]
    prismatic = [model.names[j] for j in joints if not model.is_revolute[j]]
    if prismatic:
        raise ModelError(f"joint {prismatic[0]!r} is prismatic; a robot log drives revolute joints")
    return joints


def beam_only(scenario: Scenario, robot: list[int]) -> Model:
    """`scenario`'s model with every body outside the beam massless: the beam's subtree is that of
    the body holding RFE_0 (or, with RFE_0 omitted, of the first SDE's parent)."""
    if scenario.beam is None:
        raise ModelError(f"model {scenario.name!r} has no beam; replay predicts the torques a beam exerts")
    model = scenario.model
    first = int(scenario.beam.sde_joints[0, 0])
    clamp = scenario.beam.element_bodies[0]
    clamp = int(model.parent[first]) if clamp < 0 else int(clamp)
    if clamp in robot:
        raise ModelError(
            f"the beam is clamped on body {model.names[clamp]!r}, a joint the log drives; expected the beam "
            "on a body of its own (a locked clamp joint, as in panda-strip.toml), so that its loads exclude the robot's"
        )
    keep = model.subtree[clamp] > 0.0
    return dataclasses.replace(
        model,
        mass=np.where(keep, model.mass, 0.0),
        com=np.where(keep[:, None], model.com, 0.0),
        inertia=np.where(keep[:, None, None], model.inertia, 0.0),
    )


def replay(
    scenario: Scenario,
    log: RobotLog,
    *,
    signal: str = "commanded",
    method: str | None = None,
    tail: str = "modal",
    measurement: Measurement | None = None,
) -> Replay:
    """The beam of `scenario` under the motion of `log`, from its static equilibrium at the first sample.

    The motion is simulated with `method` ("modal-radau" where a modal method does not apply); from the stop
    on the beam rings freely, simulated on with `tail` as the method (default "modal": its exact linear
    solution while the ringing is small, its split about the final equilibrium otherwise), or with `tail`
    "linear" as the exact solution of the beam linearised about its final equilibrium whatever the
    amplitude (faster; docs/validation.md measures the difference).

    Args:
      scenario: a model with a beam on a body of its own (module docstring).
      log: the robot log.
      signal: the drives follow "commanded" (q_d) or "measured" (q) positions (:func:`rfemb.io.log_drives`).
      method: the integrator during the motion (default the scenario's).
      tail: "linear" or an integrator for the free ringing after the stop.
      measurement: how the log's signal sees the torques (default the model file's, :func:`measurement_of`).
    """
    start = time.perf_counter()
    robot = robot_joints(scenario.model, scenario.drives, log.joints)
    model = beam_only(scenario, robot)
    margin = 0.0 if signal == "commanded" else 0.3
    drives = scenario.drives | dict(zip(robot, log_drives(log, signal=signal, margin=margin)))
    parts = _simulated(model, drives, float(log.t[-1]), method or scenario.solver.get("method", "modal"), tail)
    q = np.empty((log.t.size, model.n))
    Q = np.empty((log.t.size, model.n))
    for part in parts:
        inside = (log.t >= part.t0) & (log.t <= part.t1)
        q[inside], Q[inside] = part.sampled(log.t[inside])
    seen = measurement_of(scenario) if measurement is None else measurement
    return Replay(
        log,
        log.t,
        seen.seen(log.t, Q[:, robot]),
        Q[:, robot],
        seen,
        log.tau_ext,
        _tip_deflection(model, q, scenario),
        tuple(p.result for p in parts),
        metric_stop(log),
        time.perf_counter() - start,
    )


@dataclass(frozen=True, eq=False)
class _Part:
    """One span [t0, t1] s of a replay: its system, free state (M,) -> (M, 2nf) and pieces (M,) -> (M,) s."""

    t0: float
    t1: float
    system: PartitionedSystem
    free_state: object
    pieces: object
    result: SimulationResult | None = None

    def sampled(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q (M, n), Q = M q'' + F (M, n)) at times t (M,) s, by the compiled sampler."""
        out = empty_samples(t.size, self.system.model.n, 0)
        y = np.ascontiguousarray(self.free_state(t))
        sample_partitioned(free_problem(self.system), t, self.pieces(t), y, np.zeros(0, dtype=np.int64), out)
        return out.q, out.Q


def _simulated(model: Model, drives: dict, t_end: float, method: str, tail: str) -> list[_Part]:
    """The motion with `method` up to the last breakpoint, then the free ringing (`tail`)."""
    stop = max((b for d in drives.values() for b in d.breakpoints), default=0.0)
    parts, y = [], None
    if stop > 0.0:
        parts.append(_part(_modal(model, drives, stop, method)))
        y = parts[0].free_state([stop])[0]
    if tail != "linear":
        nf = model.n - len(drives)
        options = {} if y is None else {"q_free0": y[:nf], "qd_free0": y[nf:]}
        return parts + [_part(_modal(model, drives, t_end, tail, t_start=stop, **options))]
    system = PartitionedSystem(model, drives)
    linear = linearize(system, stop)
    z_eq = np.concatenate([linear.q[system.free], np.zeros(system.free.size)])
    response = linear_response(linear, z_eq, stop, z_eq if y is None else y)
    return parts + [_Part(stop, t_end, system, lambda t: response(t).T, lambda t: np.maximum(t, stop))]


def _part(result: SimulationResult) -> _Part:
    ends = np.array([b for _, b in result.segments])
    mids = np.array([0.5 * sum(seg) for seg in result.segments])
    return _Part(
        *result.t_span,
        result.system,
        result.free_state,
        lambda t: mids[np.minimum(np.searchsorted(ends, t, side="right"), ends.size - 1)],
        result,
    )


def _modal(model: Model, drives: dict, t_end: float, method: str, **options) -> SimulationResult:
    """:func:`rfemb.integrate.simulate` with `method`, or with "modal-radau" where a modal method does not apply."""
    try:
        return simulate(model, drives, t_end, method=method, fallback="raise", **options)
    except ModalNotApplicable:
        return simulate(model, drives, t_end, method="modal-radau", **options)


def _tip_deflection(model: Model, q: np.ndarray, scenario: Scenario) -> np.ndarray:
    """(N,) m: the tip in the clamp body's frame minus a rigid beam's tip, along the first bending direction."""
    first = int(scenario.beam.sde_joints[0, 0])
    bent = np.zeros((2, model.n))
    bent[1, first] = 1e-6
    rigid, normal = _tip_from_clamp(model, bent, scenario)
    return (_tip_from_clamp(model, q, scenario) - rigid) @ ((normal - rigid) / np.linalg.norm(normal - rigid))


def _tip_from_clamp(model: Model, q: np.ndarray, scenario: Scenario) -> np.ndarray:
    """(N, 3) m, the tip in the clamp body's frame (parallel to the base at q = 0) for joint coordinates q (N, n),
    by the compiled kinematics."""
    clamp = int(model.parent[int(scenario.beam.sde_joints[0, 0])])
    body, local = model.frames[scenario.tip_frame]
    position, rotation = poses(model, q, [body, clamp], np.array([local, np.zeros(3)]))
    return np.einsum("nab,na->nb", rotation[:, 1], position[:, 0] - position[:, 1])
