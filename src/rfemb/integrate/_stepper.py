"""The contract of an integrator of one smooth piece, and of the dense solution it returns.

Like SciPy's ``OdeSolver``/``DenseOutput`` pair, a :class:`PieceIntegrator` advances the free
state (q_f, q'_f) across one piece between drive breakpoints and returns a
:class:`DensePiece` over it; :func:`rfemb.integrate._simulate.simulate` chains them and keeps
the pieces as the continuous solution (``SimulationResult.dense``). Implementations:
:func:`rfemb.integrate._modal.integrate_piece` (exponential Adams after ETDRK4 steps,
:class:`~rfemb.integrate._modal.ModalPiece`),
:func:`rfemb.integrate._radau.integrate_piece` (Radau IIA-5, :class:`~rfemb.integrate._radau.RadauPiece`);
:class:`~rfemb.integrate._modal.LinearResponse`, the exact tail after the stop, is a dense piece too.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    from rfemb.dynamics import PartitionedSystem
    from rfemb.integrate._remainder import ModalSetup

__all__ = ["DensePiece", "PieceCounts", "PieceIntegrator"]


@runtime_checkable
class DensePiece(Protocol):
    """The continuous solution over [t0, t1]: callable t (M,) s -> y (2nf, M), the free state (q_f, q'_f)."""

    t0: float
    t1: float

    def __call__(self, t) -> np.ndarray: ...


class PieceCounts(NamedTuple):
    """Work of one piece.

    Attributes:
      evaluations: remainder (free-acceleration) evaluations.
      steps: steps taken.
    """

    evaluations: int
    steps: int


@runtime_checkable
class PieceIntegrator(Protocol):
    """Integrates the free state across one smooth piece [t0, t1] (s) from z0 (2nf,), steps ≤ max_step (s).

    Returns (the piece's :class:`DensePiece`, z(t1) (2nf,), :class:`PieceCounts`); raises
    :class:`rfemb.integrate._errors.ModalUnsupported` when its assumptions fail.
    """

    def __call__(
        self, system: PartitionedSystem, setup: ModalSetup, t0: float, t1: float, z0: np.ndarray, max_step: float
    ) -> tuple[DensePiece, np.ndarray, PieceCounts]: ...
