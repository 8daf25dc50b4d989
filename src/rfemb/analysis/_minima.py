"""Local minima of sampled curves (braking sweeps, robust searches), found once for all."""

from __future__ import annotations

import numpy as np

__all__ = ["local_minima", "refined_minima"]


def local_minima(values) -> np.ndarray:
    """Indices k of the interior samples with v[k-1] > v[k] ≤ v[k+1].

    Args:
      values: (N,) sampled curve.

    Returns:
      (K,) int indices, ascending.
    """
    v = np.asarray(values)
    return np.flatnonzero((v[1:-1] < v[:-2]) & (v[1:-1] <= v[2:])) + 1


def refined_minima(f, grid: np.ndarray, values: np.ndarray, xtol: float, lowest: int | None = None):
    """Every interior local minimum of the samples, refined between its grid neighbours.

    All brackets are refined together by SciPy's elementwise bracketing minimiser
    (Chandrupatla's method).

    Args:
      f: vectorised function, f(x) for an array x.
      grid: (N,) ascending abscissae.
      values: (N,) f(grid).
      xtol: absolute tolerance on x.
      lowest: refine only this many of the lowest sampled minima (None: all).

    Returns:
      (x, f(x)), two (K,) arrays.
    """
    from scipy.optimize.elementwise import find_minimum  # SciPy ≥ 1.15

    k = local_minima(values)
    if lowest is not None:
        k = np.sort(k[np.argsort(values[k], kind="stable")[:lowest]])
    if k.size == 0:
        return np.empty(0), np.empty(0)
    found = find_minimum(f, (grid[k - 1], grid[k], grid[k + 1]), tolerances={"xatol": xtol})
    return np.asarray(found.x), np.asarray(found.f_x)
