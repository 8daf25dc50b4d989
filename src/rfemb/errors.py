"""Error types of rfemb: one for bad models or input, one for numerical failure."""

from __future__ import annotations

import numpy as np

__all__ = ["ModelError", "SimulationError"]


class ModelError(ValueError):
    """A model, a drive or an input value is invalid; the message says where and why."""


class SimulationError(RuntimeError):
    """The integration failed; carries the time and state at which it did.

    Attributes:
      t: s, time of the failure.  q, qd: (n,) full joint state there (rad, m; rad/s, m/s).
    """

    def __init__(self, message: str, t: float, q: np.ndarray, qd: np.ndarray):
        self.t, self.q, self.qd = float(t), np.asarray(q), np.asarray(qd)
        def fmt(v):
            return np.array2string(v, precision=6, max_line_width=10**6, threshold=10**6)

        super().__init__(f"{message} at t = {self.t:.9g} s; q = {fmt(self.q)}, q' = {fmt(self.qd)}")
