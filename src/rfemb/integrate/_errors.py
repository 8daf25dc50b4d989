"""Why a modal method does not apply: the internal signal and the public error."""

from __future__ import annotations

import numpy as np

from rfemb._errors import SimulationError

__all__ = ["ModalUnsupported", "ModalNotApplicable"]


class ModalUnsupported(Exception):
    """The modal coordinates' assumptions do not hold; the message says which.

    Raised by the drive table, the modal split and the piece integrators; :func:`rfemb.integrate._simulate.simulate`
    turns it into a fallback or into :class:`ModalNotApplicable`.

    Attributes:
      t: s, where the check failed; None when it is not tied to a time (an uncompiled drive, the eigenbasis).
      z: (2nf,) free state (q_f, q'_f) at `t`, or None.
    """

    def __init__(self, message: str, t: float | None = None, z: np.ndarray | None = None):
        super().__init__(message)
        self.t, self.z = t, z


class ModalNotApplicable(SimulationError):
    """A modal method does not apply to this motion, and ``simulate(..., fallback="raise")`` was asked.

    Attributes:
      method: "modal" or "modal-radau".
      reason: which assumption failed.
      t, q, qd: where (:class:`rfemb.SimulationError`): the start, or the time of the failed check.
    """

    def __init__(self, method: str, reason: str, t: float, q: np.ndarray, qd: np.ndarray):
        self.method, self.reason = method, reason
        super().__init__(f"{method} integrator not applicable ({reason})", t, q, qd)

    def __reduce__(self):
        return type(self), (self.method, self.reason, self.t, self.q, self.qd)
