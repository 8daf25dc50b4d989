"""rfemb: robots carrying elastic beams.

The beam is cut into rigid finite elements joined by spring-damper elements (the modified
RFE method, bending only); robot and beam form one tree in joint coordinates whose
dynamics follow the paper's Newton-Euler / kinetostatic formulation.

The subpackages are layers, each importing only those before it (docs/architecture.md):
:mod:`rfemb.model` (tree, beams, drives) -> :mod:`rfemb.dynamics` (Eqs. 1-6, compiled
twin, partitioned system) -> :mod:`rfemb.integrate` (``simulate``) -> :mod:`rfemb.analysis`
(modes, metrics, sweeps, optimisation, robustness, shaping, ``Scenario``) -> :mod:`rfemb.io`
(model files, URDF, MJCF, result files) -> :mod:`rfemb.studies` (Dask parameter studies)
and :mod:`rfemb.paper` (the paper's scenarios, figures and report) and :mod:`rfemb.validation`
(robot logs replayed, the beam identified from them) -> the ``rfemb``
command. Every public name has one home, listed in docs/api.md.
"""

import importlib

from rfemb import analysis as analysis
from rfemb import dynamics as dynamics
from rfemb import integrate as integrate
from rfemb import io as io
from rfemb import model as model
from rfemb._errors import FallbackWarning as FallbackWarning
from rfemb._errors import ModelError as ModelError
from rfemb._errors import ModelFileError as ModelFileError
from rfemb._errors import SimulationError as SimulationError
from rfemb._version import __version__ as __version__

_LAZY = ("paper", "studies", "validation")
"""Subpackages loaded on first use (their plots and clusters need optional extras)."""

__all__ = [
    "FallbackWarning",
    "ModelError",
    "ModelFileError",
    "SimulationError",
    "__version__",
    "analysis",
    "dynamics",
    "integrate",
    "io",
    "model",
    "paper",
    "studies",
    "validation",
]


def __getattr__(name: str):
    if name in _LAZY:
        return importlib.import_module(f"rfemb.{name}")
    raise AttributeError(f"module 'rfemb' has no attribute {name!r}")
