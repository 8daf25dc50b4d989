"""rfemb: robots carrying elastic beams.

The beam is cut into rigid finite elements joined by spring-damper elements (the modified
RFE method, bending only); robot and beam form one tree in joint coordinates whose
dynamics follow the paper's Newton-Euler / kinetostatic formulation. Layers:

model (:mod:`rfemb.model._tree`, :mod:`rfemb.model._beams`) -> kinematics/dynamics
(:mod:`rfemb.dynamics._kinematics`, :mod:`rfemb.dynamics._newton_euler`) -> simulation (:mod:`rfemb.model._drives`,
:mod:`rfemb.integrate._simulate`) -> analysis (:mod:`rfemb.analysis._metrics`, :mod:`rfemb.analysis._scenario`) -> CLI.
"""

from rfemb._errors import FallbackWarning as FallbackWarning
from rfemb._errors import ModelError as ModelError
from rfemb._errors import SimulationError as SimulationError
from rfemb._version import __version__ as __version__
from rfemb.analysis._metrics import residual_vibration as residual_vibration
from rfemb.analysis._scenario import Scenario as Scenario
from rfemb.dynamics._kinematics import frame_position as frame_position
from rfemb.dynamics._kinematics import kinematics as kinematics
from rfemb.dynamics._newton_euler import inverse_dynamics as inverse_dynamics
from rfemb.dynamics._newton_euler import joint_loads as joint_loads
from rfemb.dynamics._newton_euler import mass_matrix_and_bias as mass_matrix_and_bias
from rfemb.dynamics._newton_euler import mechanical_energy as mechanical_energy
from rfemb.integrate._simulate import PartitionedSystem as PartitionedSystem
from rfemb.integrate._simulate import SimulationResult as SimulationResult
from rfemb.integrate._simulate import Status as Status
from rfemb.integrate._simulate import initial_equilibrium as initial_equilibrium
from rfemb.integrate._simulate import simulate as simulate
from rfemb.io._modelfile import load_scenario as load_scenario
from rfemb.io._results import load_result as load_result
from rfemb.io._results import save_result as save_result
from rfemb.model._beams import AttachedBeam as AttachedBeam
from rfemb.model._beams import CrossSection as CrossSection
from rfemb.model._beams import RFEBeam as RFEBeam
from rfemb.model._beams import RigidElement as RigidElement
from rfemb.model._beams import add_beam as add_beam
from rfemb.model._beams import beam_from_elements as beam_from_elements
from rfemb.model._beams import beam_from_physics as beam_from_physics
from rfemb.model._drives import AbstractDrive as AbstractDrive
from rfemb.model._drives import Braking as Braking
from rfemb.model._drives import Locked as Locked
from rfemb.model._drives import Piecewise as Piecewise
from rfemb.model._drives import Prescribed as Prescribed
from rfemb.model._drives import braking_profile as braking_profile
from rfemb.model._tree import JointKind as JointKind
from rfemb.model._tree import Model as Model
from rfemb.model._tree import TreeBuilder as TreeBuilder
from rfemb.model._tree import rod_inertia as rod_inertia
from rfemb.paper import _scenarios as scenarios
