"""Why a modal method does not apply."""

from __future__ import annotations

import numpy as np

__all__ = ["ModalUnsupported"]


class ModalUnsupported(Exception):
    """The modal coordinates' assumptions do not hold; the message says which.

    Raised by the drive table, the modal split and the piece integrators; :func:`rfemb.integrate._simulate.simulate`
    turns it into a fallback.

    Attributes:
      t: s, where the check failed; None when it is not tied to a time (an uncompiled drive, the eigenbasis).
      z: (2nf,) free state (q_f, q'_f) at `t`, or None.
    """

    def __init__(self, message: str, t: float | None = None, z: np.ndarray | None = None):
        super().__init__(message)
        self.t, self.z = t, z

