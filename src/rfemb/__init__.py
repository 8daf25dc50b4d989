"""rfemb: robots carrying elastic beams.

The beam is cut into rigid finite elements joined by spring-damper elements (the modified
RFE method, bending only); robot and beam form one tree in joint coordinates whose
dynamics follow the paper's Newton-Euler / kinetostatic formulation. Layers:

model (:mod:`rfemb.model`, :mod:`rfemb.beams`) -> kinematics/dynamics
(:mod:`rfemb.kinematics`, :mod:`rfemb.dynamics`) -> simulation (:mod:`rfemb.drives`,
:mod:`rfemb.simulation`) -> analysis (:mod:`rfemb.metrics`, :mod:`rfemb.scenarios`) -> CLI.
"""

from importlib.metadata import PackageNotFoundError, version

from . import scenarios as scenarios
from .beams import AttachedBeam as AttachedBeam
from .beams import CrossSection as CrossSection
from .beams import RFEBeam as RFEBeam
from .beams import RigidElement as RigidElement
from .beams import add_beam as add_beam
from .beams import beam_from_elements as beam_from_elements
from .beams import beam_from_physics as beam_from_physics
from .drives import AbstractDrive as AbstractDrive
from .drives import Braking as Braking
from .drives import Locked as Locked
from .drives import Piecewise as Piecewise
from .drives import Prescribed as Prescribed
from .drives import braking_profile as braking_profile
from .dynamics import inverse_dynamics as inverse_dynamics
from .dynamics import joint_loads as joint_loads
from .dynamics import mass_matrix_and_bias as mass_matrix_and_bias
from .dynamics import mechanical_energy as mechanical_energy
from .errors import FallbackWarning as FallbackWarning
from .errors import ModelError as ModelError
from .errors import SimulationError as SimulationError
from .kinematics import frame_position as frame_position
from .kinematics import kinematics as kinematics
from .metrics import residual_vibration as residual_vibration
from .modelfile import load_scenario as load_scenario
from .model import JointKind as JointKind
from .model import Model as Model
from .model import TreeBuilder as TreeBuilder
from .model import rod_inertia as rod_inertia
from .results import load_result as load_result
from .results import save_result as save_result
from .scenarios import Scenario as Scenario
from .simulation import PartitionedSystem as PartitionedSystem
from .simulation import SimulationResult as SimulationResult
from .simulation import Status as Status
from .simulation import initial_equilibrium as initial_equilibrium
from .simulation import simulate as simulate

try:
    __version__ = version("rfemb")
except PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0"
