"""Error types of rfemb: one for bad models or input, one for numerical failure."""

from __future__ import annotations

import numpy as np

__all__ = ["ModelError", "ModelFileError", "SimulationError", "FallbackWarning"]


class ModelError(ValueError):
    """A model, a drive or an input value is invalid; the message says where and why."""


class ModelFileError(ModelError):
    """A model or study file is invalid.

    The message is one line, ``FILE: KEY: what was found; expected ...``.

    Attributes:
      file: the file's path or shipped name.  key: the key path, e.g. ``beams[0].sections``
        ("" for the file as a whole).  problem: the message without file and key.
    """

    def __init__(self, file: str, key: str, problem: str):
        self.file, self.key, self.problem = str(file), key, problem
        super().__init__(f"{self.file}: {key}: {problem}" if key else f"{self.file}: {problem}")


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


class FallbackWarning(UserWarning):
    """The requested integrator does not apply to this motion and SciPy's Radau runs
    instead (the result says so in `fallback`); filter on this class to refuse or count it."""
