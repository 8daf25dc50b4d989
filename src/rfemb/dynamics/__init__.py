"""The dynamics layer: the paper's Eqs. 1-6 on a :class:`rfemb.model.Model`.

Kinematics (Eqs. 1-3) and the Newton-Euler / kinetostatic reference (Eqs. 4-6) in NumPy,
their compiled twin (Numba, equal to round-off), the split into driven and free joints
with the initial equilibrium, and the free subsystem linearised about an equilibrium.
"""

from typing import TYPE_CHECKING

from rfemb import _kernel_cache
from rfemb._lazy import lazy_exports

if TYPE_CHECKING:  # imported on first use (rfemb._lazy): a command loads only the modules it needs
    from rfemb.dynamics._compiled import fast_mass_matrix_and_bias as fast_mass_matrix_and_bias
    from rfemb.dynamics._kinematics import Kinematics as Kinematics
    from rfemb.dynamics._kinematics import frame_position as frame_position
    from rfemb.dynamics._kinematics import kinematics as kinematics
    from rfemb.dynamics._kinematics import orientations as orientations
    from rfemb.dynamics._kinematics import positions as positions
    from rfemb.dynamics._kinematics import relative_rotations as relative_rotations
    from rfemb.dynamics._linearize import LinearModel as LinearModel
    from rfemb.dynamics._linearize import linearize as linearize
    from rfemb.dynamics._newton_euler import InteractionTables as InteractionTables
    from rfemb.dynamics._newton_euler import interaction_tables as interaction_tables
    from rfemb.dynamics._newton_euler import inverse_dynamics as inverse_dynamics
    from rfemb.dynamics._newton_euler import joint_loads as joint_loads
    from rfemb.dynamics._newton_euler import mass_matrix_and_bias as mass_matrix_and_bias
    from rfemb.dynamics._newton_euler import mechanical_energy as mechanical_energy
    from rfemb.dynamics._partitioned import PartitionedSystem as PartitionedSystem
    from rfemb.dynamics._partitioned import initial_equilibrium as initial_equilibrium

_kernel_cache.check()  # before any cached kernel loads (kernels compile or load on first call)

__all__ = [
    "Kinematics",
    "kinematics",
    "relative_rotations",
    "orientations",
    "positions",
    "frame_position",
    "InteractionTables",
    "interaction_tables",
    "mass_matrix_and_bias",
    "inverse_dynamics",
    "joint_loads",
    "mechanical_energy",
    "fast_mass_matrix_and_bias",
    "PartitionedSystem",
    "initial_equilibrium",
    "LinearModel",
    "linearize",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
