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

from typing import TYPE_CHECKING

from rfemb._errors import FallbackWarning as FallbackWarning
from rfemb._errors import ModelError as ModelError
from rfemb._errors import ModelFileError as ModelFileError
from rfemb._errors import SimulationError as SimulationError
from rfemb._lazy import lazy_exports
from rfemb._version import __version__ as __version__

if TYPE_CHECKING:  # the subpackages load on first use (rfemb._lazy): a command imports only those it needs
    from rfemb import analysis as analysis
    from rfemb import dynamics as dynamics
    from rfemb import integrate as integrate
    from rfemb import io as io
    from rfemb import model as model
    from rfemb import paper as paper
    from rfemb import studies as studies
    from rfemb import validation as validation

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


__getattr__, __dir__ = lazy_exports(__name__, __file__)
