"""The prediction file of a replay: ``<log name>.pred.csv``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rfemb.io import atomic_write
from rfemb.validation._replay import Replay

__all__ = ["write_prediction"]


def write_prediction(replay: Replay, path) -> Path:
    """Write `replay` as CSV to `path` atomically and return the path: columns ``t`` (s, the log's time base),
    ``tau_ext_1..k`` (N·m, predicted), ``meas_tau_ext_1..k`` (N·m, the log's) and ``tip_deflection`` (m),
    one row per logged sample."""
    path = Path(path)
    k = replay.predicted.shape[1]
    names = ["t"] + [f"tau_ext_{j + 1}" for j in range(k)] + [f"meas_tau_ext_{j + 1}" for j in range(k)]
    table = np.column_stack([replay.t, replay.predicted, replay.measured, replay.tip_deflection])
    with atomic_write(path) as fh:
        np.savetxt(fh, table, delimiter=",", header=",".join(names + ["tip_deflection"]), comments="", fmt="%.9g")
    return path
