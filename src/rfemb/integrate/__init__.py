"""The integration layer: :func:`simulate` integrates the free joints piece by piece
between the drives' breakpoints, with the modal/ETD method (default), Radau IIA in modal
coordinates, or SciPy's solvers, and the exact linear tail after the stop.

A piece integrator follows :class:`PieceIntegrator` and returns a :class:`DensePiece`.
"""

from typing import TYPE_CHECKING

from rfemb import _kernel_cache
from rfemb._lazy import lazy_exports

if TYPE_CHECKING:  # imported on first use (rfemb._lazy): a command loads only the modules it needs
    from rfemb.integrate._errors import ModalNotApplicable as ModalNotApplicable
    from rfemb.integrate._sensitivity import state_sensitivity as state_sensitivity
    from rfemb.integrate._simulate import SimulationResult as SimulationResult
    from rfemb.integrate._simulate import Status as Status
    from rfemb.integrate._simulate import simulate as simulate
    from rfemb.integrate._simulate import warm_up as warm_up
    from rfemb.integrate._stepper import DensePiece as DensePiece
    from rfemb.integrate._stepper import PieceCounts as PieceCounts
    from rfemb.integrate._stepper import PieceIntegrator as PieceIntegrator

_kernel_cache.check()  # before any cached kernel loads (a module here may be the first to load one)

__all__ = [
    "simulate",
    "SimulationResult",
    "Status",
    "warm_up",
    "state_sensitivity",
    "ModalNotApplicable",
    "PieceIntegrator",
    "DensePiece",
    "PieceCounts",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
