"""The analysis layer: what rfemb computes from models and simulations.

Natural modes and state space, residual vibration and the vibration report, batched
braking sweeps, the braking-length optimum, robust braking, shaped stops, planned stops, damping from a
first-mode ratio, and :class:`Scenario`, a model with its drives and the settings of a test.
"""

from typing import TYPE_CHECKING

from rfemb._lazy import lazy_exports

if TYPE_CHECKING:  # imported on first use (rfemb._lazy): a command loads only the modules it needs
    from rfemb.analysis._damping import with_first_mode_ratio as with_first_mode_ratio
    from rfemb.analysis._metrics import ResidualVibration as ResidualVibration
    from rfemb.analysis._metrics import VibrationReport as VibrationReport
    from rfemb.analysis._metrics import decay_rate as decay_rate
    from rfemb.analysis._metrics import peak_driving_torques as peak_driving_torques
    from rfemb.analysis._metrics import residual_vibration as residual_vibration
    from rfemb.analysis._metrics import vibration_report as vibration_report
    from rfemb.analysis._minima import local_minima as local_minima
    from rfemb.analysis._minima import refined_minima as refined_minima
    from rfemb.analysis._modes import Cantilever as Cantilever
    from rfemb.analysis._modes import Modes as Modes
    from rfemb.analysis._modes import StateSpace as StateSpace
    from rfemb.analysis._modes import cantilever_roots as cantilever_roots
    from rfemb.analysis._modes import euler_bernoulli_hz as euler_bernoulli_hz
    from rfemb.analysis._modes import frame_jacobian as frame_jacobian
    from rfemb.analysis._modes import natural_modes as natural_modes
    from rfemb.analysis._modes import state_space as state_space
    from rfemb.analysis._modes import uniform_cantilever as uniform_cantilever
    from rfemb.analysis._optimize import BrakingOptimum as BrakingOptimum
    from rfemb.analysis._optimize import Diagnosis as Diagnosis
    from rfemb.analysis._optimize import linear_residual as linear_residual
    from rfemb.analysis._optimize import optimize_braking as optimize_braking
    from rfemb.analysis._plan import Limits as Limits
    from rfemb.analysis._plan import StopPlan as StopPlan
    from rfemb.analysis._plan import controller_samples as controller_samples
    from rfemb.analysis._plan import min_time_stop as min_time_stop
    from rfemb.analysis._plan import plan_stop as plan_stop
    from rfemb.analysis._plan import planned_joints as planned_joints
    from rfemb.analysis._plan_advisor import StopAdvice as StopAdvice
    from rfemb.analysis._plan_advisor import StopAdvisor as StopAdvisor
    from rfemb.analysis._plan_advisor import StopState as StopState
    from rfemb.analysis._plan_baseline import double_s as double_s
    from rfemb.analysis._plan_baseline import min_jerk_drives as min_jerk_drives
    from rfemb.analysis._plan_baseline import motion_scenario as motion_scenario
    from rfemb.analysis._plan_baseline import time_optimal_drives as time_optimal_drives
    from rfemb.analysis._plan_baseline import zv_drives as zv_drives
    from rfemb.analysis._plan_task import FrameTarget as FrameTarget
    from rfemb.analysis._plan_task import along_bending as along_bending
    from rfemb.analysis._plan_task import frame_target as frame_target
    from rfemb.analysis._plan_task import held_at as held_at
    from rfemb.analysis._plan_task import task_joints as task_joints
    from rfemb.analysis._robust import RobustResult as RobustResult
    from rfemb.analysis._robust import perturbed_scenario as perturbed_scenario
    from rfemb.analysis._robust import robust_braking as robust_braking
    from rfemb.analysis._scenario import Scenario as Scenario
    from rfemb.analysis._shaping import Mode as Mode
    from rfemb.analysis._shaping import StopComparison as StopComparison
    from rfemb.analysis._shaping import compare_stops as compare_stops
    from rfemb.analysis._shaping import first_mode as first_mode
    from rfemb.analysis._shaping import shape as shape
    from rfemb.analysis._shaping import shaped_scenario as shaped_scenario
    from rfemb.analysis._shaping import stop_drive as stop_drive
    from rfemb.analysis._sweep import SweepResult as SweepResult
    from rfemb.analysis._sweep import braking_sweep as braking_sweep

__all__ = [
    "Scenario",
    "Modes",
    "natural_modes",
    "StateSpace",
    "state_space",
    "frame_jacobian",
    "Cantilever",
    "uniform_cantilever",
    "euler_bernoulli_hz",
    "cantilever_roots",
    "ResidualVibration",
    "residual_vibration",
    "VibrationReport",
    "vibration_report",
    "decay_rate",
    "peak_driving_torques",
    "local_minima",
    "refined_minima",
    "with_first_mode_ratio",
    "SweepResult",
    "braking_sweep",
    "BrakingOptimum",
    "Diagnosis",
    "optimize_braking",
    "linear_residual",
    "RobustResult",
    "robust_braking",
    "perturbed_scenario",
    "StopComparison",
    "compare_stops",
    "stop_drive",
    "shaped_scenario",
    "shape",
    "Mode",
    "first_mode",
    "Limits",
    "StopPlan",
    "plan_stop",
    "planned_joints",
    "double_s",
    "motion_scenario",
    "time_optimal_drives",
    "min_jerk_drives",
    "zv_drives",
    "FrameTarget",
    "along_bending",
    "frame_target",
    "held_at",
    "task_joints",
    "min_time_stop",
    "controller_samples",
    "StopState",
    "StopAdvice",
    "StopAdvisor",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
