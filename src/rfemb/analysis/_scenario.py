"""A model with its drives and the settings of one braking test (DESIGN §3).

The braking profile of DESIGN §3: braking starts at t_bo = T_eq - Δt_b/2 and stops at
t_bf = T_eq + Δt_b/2, so the final pose is the same for every Δt_b; the simulation runs to
t_bf + :data:`SETTLE` and the residual vibration is measured from t_bf + :data:`WINDOW_DELAY`.
The paper's two scenarios are built by :mod:`rfemb.paper._scenarios`, other ones by the model
files (:mod:`rfemb.io._modelfile`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

from rfemb._errors import ModelError
from rfemb._validate import number
from rfemb.dynamics import PartitionedSystem, linearize
from rfemb.model import AttachedBeam, Braking, Model, braking_profile

if TYPE_CHECKING:  # the engine below is imported where it is used: `rfemb check` needs none of it
    from rfemb.analysis._metrics import ResidualVibration
    from rfemb.analysis._modes import Modes
    from rfemb.integrate import SimulationResult

__all__ = ["Scenario", "SETTLE", "WINDOW_DELAY", "braking_timing"]

SETTLE = 1.5
"""s simulated after the stop."""

WINDOW_DELAY = 0.05
"""s after the stop before the residual-vibration window opens."""


@dataclass(frozen=True, eq=False)
class Scenario:
    """A model with its drives and the settings of one braking test.

    Attributes:
      name: e.g. "planar", "spatial" or a model file's name.  model: the tree.  drives: joint index -> drive.
      braking_time: Δt_b, s.  damping: SDE damping c, N·m·s/rad.
      t_brake: t_bo, s.  t_stop: t_bf, s.  t_end: s.
      vertical: index (1 = y, 2 = z) of the vertical base axis.
      residual_joints: 0-based SDE joints whose residual range is reported (paper: 4; 6, 7).
      tip_frame: name of the beam-tip frame.  gripper_joint: 0-based joint holding the beam.
      equivalent_time: T_eq, s (each braked joint moves w·T_eq in total).
      rfe: "modified" or "classical" (the beam's RFE method).  beam: where the beam's SDE
        joints are (:class:`rfemb.model.AttachedBeam`).
      source: where the scenario came from: a model file's path, a shipped model's name, or
        "python" (built in Python, e.g. by :mod:`rfemb.paper._scenarios`).  source_sha256:
        SHA-256 (hex) of the model file's bytes and of every file it references, None for "python".
      parameters: the scenario's defining parameters (JSON-compatible), for result metadata.
      solver: default options of :meth:`simulate` (method, rtol, atol).  loads_at: joints
        whose loads are recorded besides the gripper's.

    A scenario from a model file without braking drives has `braking_time` and
    `equivalent_time` None; `t_brake` and `t_stop` are then its drives' first and last
    breakpoints.
    """

    name: str
    model: Model
    drives: dict
    braking_time: float
    damping: float
    t_brake: float
    t_stop: float
    t_end: float
    vertical: int
    residual_joints: tuple[int, ...]
    tip_frame: str
    gripper_joint: int
    equivalent_time: float
    rfe: str = "modified"
    beam: AttachedBeam | None = None
    source: str = "python"
    source_sha256: str | None = None
    parameters: dict = dataclasses.field(default_factory=dict)
    solver: dict = dataclasses.field(default_factory=dict)
    loads_at: tuple[int, ...] = ()

    def with_braking(self, braking_time: float, *, t_end: float | None = None) -> Scenario:
        """The same model and robot with another braking length Δt_b (no model rebuild)."""
        braked = sorted(j for j, d in self.drives.items() if isinstance(d, Braking))
        if not braked:
            raise ModelError(f"scenario {self.name!r} has no braking drive, so its braking length cannot change")
        speeds = [self.drives[j].speed for j in braked]
        starts = [self.drives[j].start for j in braked]
        profile, t_brake, t_stop, end = braking_timing(
            braking_time, self.equivalent_time, t_end, speeds, starts, self.t_end - self.t_stop
        )
        drives = self.drives | dict(zip(braked, profile))
        return dataclasses.replace(
            self, drives=drives, braking_time=float(braking_time), t_brake=t_brake, t_stop=t_stop, t_end=end
        )

    @property
    def window(self) -> tuple[float, float]:
        """Residual-vibration window (t_bf + 0.05 s, t_end), s."""
        return self.t_stop + WINDOW_DELAY, self.t_end

    def simulate(self, **options) -> SimulationResult:
        """:func:`rfemb.integrate.simulate` of this scenario (options passed through);
        the gripper joint's loads are always recorded."""
        from rfemb.integrate import simulate

        loads = tuple(options.pop("loads_at", ())) + self.loads_at + (self.gripper_joint,)
        return simulate(self.model, self.drives, self.t_end, loads_at=loads, **(self.solver | options))

    @cached_property
    def system(self) -> PartitionedSystem:
        """The model split by the drives into driven and free joints (built once)."""
        return PartitionedSystem(self.model, self.drives)

    def modes(self, t: float | None = None) -> Modes:
        """Natural modes of the beam linearised at time `t` (s; default t_stop, the final pose)."""
        from rfemb.analysis._modes import natural_modes

        return natural_modes(linearize(self.system, self.t_stop if t is None else t))

    def residual(self, result: SimulationResult, **options) -> ResidualVibration:
        """:func:`rfemb.analysis.residual_vibration` of `result` over this scenario's window,
        at its tip frame, vertical axis and residual joints (`options` passed through)."""
        from rfemb.analysis._metrics import residual_vibration

        options = {"frame": self.tip_frame, "vertical": self.vertical, "joints": self.residual_joints} | options
        return residual_vibration(result, self.window, **options)


def braking_timing(
    braking_time: float, t_eq: float, t_end: float | None, speeds, starts=None, settle: float = SETTLE
) -> tuple[list, float, float, float]:
    """The braked drives' profile and the test's times (validated).

    Args:
      braking_time: Δt_b, s.
      t_eq: T_eq, s (each braked joint moves w·T_eq in total).
      t_end: s, or None for t_bf + `settle`.
      speeds: (k,) phase-A speeds of the braked joints, rad/s (m/s).
      starts: (k,) their positions at t = 0, or None (zeros).
      settle: s simulated after the stop when `t_end` is None.

    Returns:
      (k :class:`rfemb.model.Braking` drives, t_bo s, t_bf s, t_end s).
    """
    profile = braking_profile(speeds, braking_time, equivalent_time=t_eq, starts=starts)
    t_stop = profile[0].t_stop
    end = t_stop + settle if t_end is None else number("t_end", t_end, low=0.0, strict=True)
    if end <= t_stop + WINDOW_DELAY:
        raise ModelError(f"`t_end` must exceed t_stop + {WINDOW_DELAY} s = {t_stop + WINDOW_DELAY:.4g} s, got {end}")
    return profile, profile[0].t_brake, t_stop, end
