"""The model layer: a tree of rigid bodies and 1-DOF joints, the beams cut into rigid
finite elements (RFE) and spring-damper elements (SDE), and the drives that prescribe the
robot's joints.

Nothing here computes dynamics; :mod:`rfemb.dynamics` does, on a compiled :class:`Model`.
"""

from typing import TYPE_CHECKING

from rfemb._lazy import lazy_exports

if TYPE_CHECKING:  # imported on first use (rfemb._lazy): a command loads only the modules it needs
    from rfemb.model._beams import AttachedBeam as AttachedBeam
    from rfemb.model._beams import CrossSection as CrossSection
    from rfemb.model._beams import RFEBeam as RFEBeam
    from rfemb.model._beams import RigidElement as RigidElement
    from rfemb.model._beams import add_beam as add_beam
    from rfemb.model._beams import beam_from_elements as beam_from_elements
    from rfemb.model._beams import beam_from_physics as beam_from_physics
    from rfemb.model._beams import timoshenko_shear_coefficient as timoshenko_shear_coefficient
    from rfemb.model._drives import AbstractDrive as AbstractDrive
    from rfemb.model._drives import Braking as Braking
    from rfemb.model._drives import Locked as Locked
    from rfemb.model._drives import Piecewise as Piecewise
    from rfemb.model._drives import PolynomialDrive as PolynomialDrive
    from rfemb.model._drives import Prescribed as Prescribed
    from rfemb.model._drives import braking_profile as braking_profile
    from rfemb.model._tree import JointKind as JointKind
    from rfemb.model._tree import Model as Model
    from rfemb.model._tree import TreeBuilder as TreeBuilder
    from rfemb.model._tree import axis_symmetric_inertia as axis_symmetric_inertia
    from rfemb.model._tree import rod_inertia as rod_inertia

__all__ = [
    "JointKind",
    "TreeBuilder",
    "Model",
    "rod_inertia",
    "axis_symmetric_inertia",
    "CrossSection",
    "RigidElement",
    "RFEBeam",
    "AttachedBeam",
    "beam_from_physics",
    "beam_from_elements",
    "add_beam",
    "timoshenko_shear_coefficient",
    "AbstractDrive",
    "PolynomialDrive",
    "Braking",
    "Locked",
    "Piecewise",
    "Prescribed",
    "braking_profile",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
