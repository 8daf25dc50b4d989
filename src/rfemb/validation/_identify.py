"""Identification of a beam's stiffness and damping from robot logs: least squares on the measured torques.

What is fitted: the free decay of every log, the measured external joint torques after its stop
(:func:`rfemb.validation.metric_stop`), band-passed as the metric does (1.5–6 Hz). In that band
the beam rings in its first mode alone (the second is six times higher), so the model of a decay is
that mode's response at the log's final pose,

    tau(t) = Re(a · u · exp(λ (t - t0))),   u = (∂F_d/∂q_f + λ² M_df) φ,

with λ, φ the first mode of the beam linearised there (robot at rest), u its pattern of joint
torques, and a one complex amplitude per log (how hard the motion or the strike excited it,
fitted linearly: variable projection). The parameters, shared by every log: the stiffness scale s
of the beam's SDEs and the first-mode damping ratio ζ₁ (at the model's own pose, as the model
file's ``first_mode_ratio``). Only the first mode is in the data, so only its damping is fitted;
the higher modes keep the stiffness-proportional damping that ζ₁ sets.

Each log is linearised once at the model's parameters; a trial (s, ζ₁) then changes only the SDE
springs and dampers of those linearisations (K = K_other + s·K_SDE, C = C_other + τ·K_SDE), so an
evaluation is a few small eigenproblems and filters. Every log counts alike: its residuals are
divided by the RMS of its band-passed measurement. Residuals are sampled every
1/(2·6 Hz) s, about independent in the band, for the confidence intervals (from the Jacobian at
the optimum, σ² = SSR/(N - 2)).

A linear filter of the measured signal does not change a decay's λ (only its complex amplitude), so the
beam's fit is immune to the filter of ``tau_ext_hat_filtered``; the filter itself is fitted apart, the
logged ``tau_ext`` against the joint torque sensors' ``tau_J`` (:func:`fit_measurement`), for replay's
predictions of the logged signal (:class:`rfemb.validation.Measurement`).
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis import Scenario
from rfemb.dynamics import PartitionedSystem, fast_mass_matrix_and_bias, linearize
from rfemb.io import RobotLog
from rfemb.model import Locked
from rfemb.validation._measurement import Measurement
from rfemb.validation._metric import BAND, GRID, WINDOW, band_passed
from rfemb.validation._replay import beam_only, metric_stop, robot_joints

__all__ = ["Identified", "identify", "fit_measurement", "fitted_document"]

SPACING = 1.0 / (2.0 * BAND[1])
"""s, the spacing of the fitted residuals: about independent samples of a band-limited signal."""
BOUNDS = ((0.5, 1e-4), (2.0, 0.3))
"""(lower, upper) of (stiffness scale, first-mode damping ratio)."""
BOUNDS_FILTER = (1e-4, 0.3)
"""s, (lower, upper) of the measurement filter's time constant."""
LEAD = 0.5
"""s, how long before the metric's window :func:`fit_measurement` starts the filter."""


@dataclass(frozen=True)
class _Linear:
    """A pose's free subsystem with the SDE springs and dampers kept apart (nf free coordinates, k robot joints).

    Attributes:
      M, K_other, C_other: (nf, nf) mass, stiffness and damping without the beam's SDE springs and dampers.
      k_sde: (nf,) N·m/rad, the model's SDE stiffness on each free coordinate (0 elsewhere).
      gravity: (k, nf) N·m/rad, ∂F_d/∂q_f, the robot joints' static torques per free coordinate.
      coupling: (k, nf) kg·m², M_df.
    """

    M: np.ndarray
    K_other: np.ndarray
    C_other: np.ndarray
    k_sde: np.ndarray
    gravity: np.ndarray
    coupling: np.ndarray

    def first_mode(self, scale: float, tau: float) -> tuple[complex, np.ndarray]:
        """(λ 1/s, φ (nf,)) of the lowest oscillating mode with SDE stiffness × `scale` and damping τ·k_sde."""
        nf = self.M.shape[0]
        K = self.K_other + np.diag(scale * self.k_sde)
        C = self.C_other + np.diag(tau * self.k_sde)
        Minv = np.linalg.inv(self.M)
        A = np.block([[np.zeros((nf, nf)), np.eye(nf)], [-Minv @ K, -Minv @ C]])
        lam, V = np.linalg.eig(A)
        oscillating = np.flatnonzero(lam.imag > 1e-9)
        if oscillating.size == 0:
            raise ModelError(f"no oscillating mode at stiffness scale {scale:g}; expected a vibrating beam")
        i = oscillating[np.argmin(np.abs(lam[oscillating]))]
        return complex(lam[i]), V[:nf, i]

    def loss_time(self, scale: float, ratio: float) -> float:
        """s, τ giving the first undamped mode the damping ratio `ratio` (modal projection)."""
        K = self.K_other + np.diag(scale * self.k_sde)
        w2, vecs = _undamped(self.M, K)
        phi = vecs[:, 0]
        m = phi @ self.M @ phi
        return float((2.0 * ratio * np.sqrt(w2[0]) * m - phi @ self.C_other @ phi) / (phi @ (self.k_sde * phi)))


def _undamped(M: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from scipy.linalg import eigh

    return eigh(K, M)


@dataclass(frozen=True)
class _Decay:
    """One log's free decay: the band-passed measurement and the linearisation at its final pose."""

    name: str
    t: np.ndarray  # (M,) s, the metric's 1 ms grid
    picks: np.ndarray  # indices of the fitted samples, every SPACING s
    measured: np.ndarray  # (M, k) N·m, band-passed
    scale: float  # N·m, RMS of the band-passed measurement
    linear: _Linear


def _linear_at(scenario: Scenario, drives: dict, robot: list[int]) -> _Linear:
    """The :class:`_Linear` of the beam-only model at rest in the pose of `drives`."""
    model = beam_only(scenario, robot)
    system = PartitionedSystem(model, drives)
    lin = linearize(system, 0.0)
    free = system.free
    sde = np.zeros(model.n, dtype=bool)
    sde[scenario.beam.sde_joints.ravel()] = True
    k_sde = np.where(sde[free], model.stiffness[free], 0.0)
    c_sde = np.where(sde[free], model.damping[free], 0.0)
    M, F = fast_mass_matrix_and_bias(model, lin.q, np.zeros(model.n))
    gravity = np.empty((len(robot), free.size))
    h = 1e-6
    for a, j in enumerate(free):
        up, down = lin.q.copy(), lin.q.copy()
        up[j] += h
        down[j] -= h
        gravity[:, a] = (
            fast_mass_matrix_and_bias(model, up, np.zeros(model.n))[1][robot]
            - fast_mass_matrix_and_bias(model, down, np.zeros(model.n))[1][robot]
        ) / (2 * h)
    return _Linear(lin.M, lin.K - np.diag(k_sde), lin.C - np.diag(c_sde), k_sde, gravity, M[np.ix_(robot, free)])


def _decay(scenario: Scenario, log: RobotLog) -> _Decay:
    robot = robot_joints(scenario.model, scenario.drives, log.joints)
    drives = scenario.drives | {j: Locked(float(v)) for j, v in zip(robot, log.q_d[-1])}
    t, y = band_passed(log.t, log.tau_ext, metric_stop(log))
    picks = np.arange(0, t.size, max(round(SPACING / GRID), 1))
    scale = float(np.sqrt((y[picks] ** 2).mean()))
    return _Decay(log.name, t, picks, y, scale, _linear_at(scenario, drives, robot))


def _basis(decay: _Decay, scale: float, tau: float) -> np.ndarray:
    """(M, k, 2) the band-passed real and imaginary parts of the first mode's torques, amplitude 1."""
    from scipy.signal import butter, sosfiltfilt

    lam, phi = decay.linear.first_mode(scale, tau)
    u = (decay.linear.gravity + lam**2 * decay.linear.coupling) @ phi
    wave = np.exp(lam * (decay.t - decay.t[0]))[:, None] * u[None, :]
    parts = np.concatenate([wave.real, -wave.imag], axis=1)
    sos = butter(4, BAND, btype="bandpass", fs=1.0 / GRID, output="sos")
    filtered = sosfiltfilt(sos, parts - parts.mean(axis=0), axis=0)
    k = u.size
    return np.stack([filtered[:, :k], filtered[:, k:]], axis=2)


def _residuals(decay: _Decay, scale: float, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """(residuals at the picked samples (P·k,), divided by the log's scale; the fitted amplitude (2,))."""
    X = _basis(decay, scale, tau)[decay.picks]
    y = decay.measured[decay.picks]
    design = X.reshape(-1, 2)
    amplitude, *_ = np.linalg.lstsq(design, y.ravel(), rcond=None)
    return (y.ravel() - design @ amplitude) / decay.scale, amplitude


@dataclass(frozen=True)
class Identified:
    """The beam identified from logs (:func:`identify`).

    Attributes:
      stiffness_scale: the SDE stiffness relative to the model's; ci: its 95 % half-width.
      damping_ratio: ζ₁, the first mode's damping ratio at the model's pose; damping_ci: its 95 % half-width.
      frequencies: log name -> (Hz, ζ) of the identified first mode at the log's final pose.
      fit: the normalised RMS residual over every log's band-passed decay (0 is perfect).
      logs: the names of the logs used.  evaluations: residual evaluations.  wall_time: s (reading the logs excluded).
      measurement: the :class:`rfemb.validation.Measurement` of the logs' tau_ext (:func:`fit_measurement`).
    """

    stiffness_scale: float
    stiffness_ci: float
    damping_ratio: float
    damping_ci: float
    frequencies: dict
    fit: float
    logs: tuple[str, ...]
    evaluations: int
    wall_time: float
    measurement: Measurement


def identify(scenario: Scenario, logs, *, start=(1.0, 0.01)) -> Identified:
    """The stiffness scale and first-mode damping ratio of `scenario`'s beam that fit the free decays of `logs`.

    Args:
      scenario: a model with a beam on a body of its own (:func:`rfemb.validation.replay`).
      logs: the :class:`rfemb.io.RobotLog` to fit (motions or impulse tests, any orientation).
      start: (stiffness scale, ζ₁) to start from.
    """
    from scipy.optimize import least_squares

    begin = time.perf_counter()
    logs = list(logs)
    if not logs:
        raise ModelError("identify needs at least one log")
    decays = [_decay(scenario, log) for log in logs]
    reference = _linear_at(scenario, scenario.drives, robot_joints(scenario.model, scenario.drives, logs[0].joints))
    count = [0]

    def residuals(x):
        count[0] += 1
        tau = reference.loss_time(x[0], x[1])  # the first mode's ratio at the model's pose, as first_mode_ratio
        return np.concatenate([_residuals(d, x[0], tau)[0] for d in decays])

    solution = least_squares(residuals, np.array(start, dtype=float), bounds=BOUNDS, x_scale=(0.01, 0.002))
    J, r = solution.jac, solution.fun
    sigma2 = float(r @ r) / max(r.size - 2, 1)
    half = 1.96 * np.sqrt(np.diag(np.linalg.pinv(J.T @ J)) * sigma2)
    scale, ratio = (float(v) for v in solution.x)
    tau = reference.loss_time(scale, ratio)
    frequencies = {}
    for d in decays:
        lam, _ = d.linear.first_mode(scale, tau)
        frequencies[d.name] = (abs(lam) / (2 * np.pi), -lam.real / abs(lam))
    measured = np.concatenate([d.measured[d.picks].ravel() / d.scale for d in decays])
    measurement = fit_measurement(logs)
    return Identified(
        scale,
        float(half[0]),
        ratio,
        float(half[1]),
        frequencies,
        float(np.linalg.norm(r) / np.linalg.norm(measured)),
        tuple(d.name for d in decays),
        count[0],
        time.perf_counter() - begin,
        measurement,
    )


def fitted_document(scenario: Scenario, identified: Identified, folder: Path) -> dict:
    """The model-file document of `scenario` with the identified beam: stiffness_scale × the fitted scale,
    damping ``{first_mode_ratio = ζ₁}``, the fitted ``[measurement]``; relative file references made absolute
    (from `folder`, the model's)."""
    document = copy.deepcopy(scenario.parameters["model"])
    beam = document["beams"][0]
    beam["stiffness_scale"] = float(beam.get("stiffness_scale", 1.0)) * identified.stiffness_scale
    beam["damping"] = {"first_mode_ratio": identified.damping_ratio}
    document["measurement"] = identified.measurement.document()
    robot = document.get("robot")
    if robot and "urdf" in robot and not str(robot["urdf"]).startswith("rfemb:"):
        robot["urdf"] = str((folder / robot["urdf"]).resolve())
    return document


def fit_measurement(logs) -> Measurement:
    """The :class:`rfemb.validation.Measurement` that turns each log's joint torque sensors ``tau_J`` into its
    ``tau_ext`` over the metric's window: least squares on (time constant, gain; the gain projected out), both
    band-passed as the metric, every log weighing alike, residuals every :data:`SPACING` s (the filter started
    :data:`LEAD` s before the window, ≥ 10 time constants: its start does not show).

    Args:
      logs: the :class:`rfemb.io.RobotLog` to fit.
    """
    from scipy.optimize import minimize_scalar

    pairs = []
    for log in logs:
        stop = metric_stop(log)
        near = (log.t >= stop + WINDOW[0] - LEAD) & (log.t <= stop + WINDOW[1] + GRID)
        estimate = band_passed(log.t, log.tau_ext, stop)[1]
        picks = np.arange(0, estimate.shape[0], max(round(SPACING / GRID), 1))
        pairs.append(
            (log.t[near], log.tau_J[near], stop, estimate[picks], picks, np.sqrt((estimate[picks] ** 2).mean()))
        )
    if not pairs:
        raise ModelError("fit_measurement needs at least one log")

    def shapes(time_constant):  # the band-passed filtered sensors at gain 1 (the gain is linear: projected out)
        seen = Measurement(time_constant)
        return [(band_passed(t, seen.seen(t, tau), stop)[1][p]).ravel() / w for t, tau, stop, _, p, w in pairs]

    target = np.concatenate([pair[3].ravel() / pair[5] for pair in pairs])

    def projected(time_constant):
        x = np.concatenate(shapes(time_constant))
        return float(np.sum((target - (x @ target) / (x @ x) * x) ** 2))

    T = float(minimize_scalar(projected, bounds=BOUNDS_FILTER, method="bounded", options={"xatol": 1e-6}).x)
    x = np.concatenate(shapes(T))
    gain = float((x @ target) / (x @ x))
    r = target - gain * x
    h = 1e-5  # s: the Jacobian in the time constant by central differences, for the intervals
    J = np.column_stack([gain * (np.concatenate(shapes(T + h)) - np.concatenate(shapes(T - h))) / (2 * h), x])
    half = 1.96 * np.sqrt(np.diag(np.linalg.pinv(J.T @ J)) * float(r @ r) / max(r.size - 2, 1))
    return Measurement(
        float(T), gain, float(half[0]), float(half[1]), float(np.linalg.norm(r) / np.linalg.norm(target))
    )
