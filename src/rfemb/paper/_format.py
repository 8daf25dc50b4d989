"""How the paper layer writes numbers in titles, captions and the report."""

from __future__ import annotations

import numpy as np

__all__ = ["braking_label", "vector_label"]


def braking_label(braking_time: float) -> str:
    """A braking length, s, for titles: 2.0, 1.9, 0.509 (one decimal kept on whole seconds)."""
    return f"{braking_time:.1f}" if float(braking_time).is_integer() else f"{braking_time:g}"


def vector_label(v) -> str:
    """A (3,) vector with two decimals, "-0.00" written "0.00": "(0.71, 0.00, -0.71)"."""
    return "(" + ", ".join(f"{x + 0.0:.2f}" for x in np.round(v, 2)) + ")"
