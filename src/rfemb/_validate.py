"""Input validators shared by every entry point: the builder, the beams, the drives, the
model files, the URDF importer and the MJCF export check numbers, vectors and inertias
with these functions, so that one rule holds everywhere.

Each raises :class:`rfemb.ModelError` with the place (`where`), the argument's name, what
was expected and what was found. :func:`inertia_problem` returns the problem as text
instead, for readers that report it at a key path of their own (model files, URDF).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from rfemb._errors import ModelError

__all__ = [
    "array",
    "check_inertia",
    "finite_number",
    "finite_values",
    "inertia_problem",
    "number",
    "unit_vector",
    "vector3",
    "within",
]

_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}

INERTIA_RTOL = 1e-9
"""Tolerance of the inertia rule, relative to the tensor's largest entry: symmetry, the
smallest principal moment (≥ -tol) and the triangle inequality (I1 + I2 ≥ I3 - tol)."""


def _prefix(where: str | None, name: str) -> str:
    return f"{where}: `{name}`" if where else f"`{name}`"


def _numeric(value) -> bool:
    """A real number that is not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def finite_number(
    name: str, value, expected: str = "a finite number", valid=lambda v: True, *, where: str | None = None
) -> float:
    """`value` as a float if it is a finite real number (not a bool) for which `valid` holds,
    else ModelError "`name` must be `expected`, got `value`".

    Args:
      name: the argument's name, for the message.
      value: an int or float.
      expected: what a valid value is, for the message ("in (0, 0.5]").
      valid: predicate on the float value.
      where: the caller, e.g. "add_beam" (None: no prefix).
    """
    if not (_numeric(value) and math.isfinite(value) and valid(float(value))):
        raise ModelError(f"{_prefix(where, name)} must be {expected}, got {value!r}")
    return float(value)


def finite_values(name: str, values, expected: str, valid) -> np.ndarray:
    """`values` as a non-empty 1-D float array of finite values for which `valid(array)` holds,
    else ModelError "`name` must be a non-empty 1-D sequence of finite values `expected`".

    Args:
      name: the argument's name, for the message.
      values: a number or a 1-D sequence of numbers.
      expected: what valid values are, for the message ("> 0").
      valid: predicate on the (N,) array.
    """
    try:
        v = np.atleast_1d(np.asarray(values, dtype=float))
    except (TypeError, ValueError):
        v = None
    if v is None or v.ndim != 1 or v.size == 0 or not np.isfinite(v).all() or not valid(v):
        raise ModelError(f"`{name}` must be a non-empty 1-D sequence of finite values {expected}, got {values!r}")
    return v


def bounds(
    low: float | None = None, strict: bool = False, high: float | None = None
) -> tuple[str, Callable[[float], bool]]:
    """The one rule for a bounded number: its text ("> 0 and ≤ 2") and its predicate.

    Args:
      low: lower bound (None: none).
      strict: the lower bound is exclusive (> low) instead of inclusive (≥ low).
      high: inclusive upper bound (None: none).

    Returns:
      (text, valid): text is "" without bounds; valid(v) is True for v within them.
    """
    parts = [] if low is None else [f"{'>' if strict else '≥'} {low:g}"]
    parts += [] if high is None else [f"≤ {high:g}"]
    return " and ".join(parts), lambda v: within(v, low, strict, high)


def within(value: float, low: float | None = None, strict: bool = False, high: float | None = None) -> bool:
    """The predicate of :func:`bounds` without its text (the fast path of every check that passes).

    Args:
      value: the number.
      low: lower bound (None: none).
      strict: the lower bound is exclusive.
      high: inclusive upper bound (None: none).
    """
    above = low is None or (value > low if strict else value >= low)
    return above and (high is None or value <= high)


def number(
    name: str,
    value,
    *,
    where: str | None = None,
    low: float | None = None,
    strict: bool = False,
    high: float | None = None,
) -> float:
    """:func:`finite_number` within :func:`bounds`: ≥ `low` (> with `strict`) and ≤ `high`.

    Args:
      name: the argument's name, for the message.
      value: an int or float (not a bool).
      where: the caller, e.g. "add_beam" or "joint 'j1'" (None: no prefix).
      low: lower bound (None: none).
      strict: the lower bound is exclusive (> low) instead of inclusive (≥ low).
      high: inclusive upper bound (None: none).
    """
    if _numeric(value) and math.isfinite(value) and within(float(value), low, strict, high):
        return float(value)  # the usual case, without building the message
    text, valid = bounds(low, strict, high)
    expected = f"a finite number {text}" if text else "a finite number"
    return finite_number(name, value, expected, valid, where=where)


def array(
    name: str, value, *, where: str | None = None, shape: tuple | None = None, low: float | None = None
) -> np.ndarray:
    """`value` as a finite float array (of `shape` if given, entries ≥ `low` if given), else ModelError.

    Args:
      name: the argument's name, for the message.
      value: array-like of numbers.
      where: the caller (None: no prefix).
      shape: required shape (None: any).
      low: inclusive lower bound of every entry (None: none).
    """
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ModelError(f"{_prefix(where, name)} must be an array of numbers, got {value!r}") from None
    if shape is not None and a.shape != tuple(shape):
        raise ModelError(f"{_prefix(where, name)} must have shape {tuple(shape)}, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ModelError(f"{_prefix(where, name)} must be finite, got {a.tolist()}")
    if low is not None and (a < low).any():
        raise ModelError(f"{_prefix(where, name)} must be ≥ {low:g}, got {a.tolist()}")
    return a


def vector3(name: str, value, *, where: str) -> np.ndarray:
    """`value` as a finite (3,) float array; "x", "y", "z" (optionally signed) name the base axes.

    Args:
      name: the argument's name, for the message.
      value: a 3-vector or an axis name.
      where: the caller, for the message.
    """
    if isinstance(value, str):
        key = value.strip().lstrip("+-")
        if key not in _AXES:
            raise ModelError(f"{where}: `{name}` must be 'x', 'y', 'z' or a 3-vector, got {value!r}")
        sign = -1.0 if value.strip().startswith("-") else 1.0
        return sign * np.array(_AXES[key])
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{where}: `{name}` must be a 3-vector of numbers, got {value!r}") from None
    if v.shape != (3,):
        raise ModelError(f"{where}: `{name}` must have shape (3,), got shape {v.shape}")
    if not all(map(math.isfinite, v.tolist())):
        raise ModelError(f"{where}: `{name}` must be finite, got {v.tolist()}")
    return v


def unit_vector(name: str, value, *, where: str) -> np.ndarray:
    """:func:`vector3` normalised; a zero vector is refused.

    Args:
      name: the argument's name, for the message.
      value: a 3-vector or an axis name.
      where: the caller, for the message.
    """
    v = vector3(name, value, where=where)
    norm = math.sqrt(v.dot(v))  # np.linalg.norm's own formula for a vector, without its dispatch
    if norm < 1e-12:
        raise ModelError(f"{where}: `{name}` must be a non-zero vector, got {v.tolist()}")
    return v / norm


def inertia_problem(mass: float, tensor: np.ndarray) -> str | None:
    """What is wrong with a body's inertia, as "found ...; expected ...", or None.

    The one rule of rfemb: a body of mass m > 0 has a finite, symmetric, positive
    semi-definite tensor about its COM whose principal moments satisfy the triangle
    inequality I1 + I2 ≥ I3 (a thin rod's zero axial moment is allowed); a massless body
    has a zero tensor. Tolerances: :data:`INERTIA_RTOL` of the largest entry.

    Args:
      mass: kg, finite and ≥ 0 (checked by the caller).
      tensor: (3, 3) kg·m² about the COM.
    """
    tensor = np.asarray(tensor, dtype=float)
    flat = sum(tensor.tolist(), []) if tensor.shape == (3, 3) else None  # 9 floats: no NumPy calls on the way
    if flat is None or not all(map(math.isfinite, flat)):
        return f"found a tensor of shape {tensor.shape} with entries {tensor.tolist()}; expected a finite 3 × 3 tensor"
    scale = max(map(abs, flat))
    if mass == 0.0:
        return (
            None
            if scale == 0.0
            else (
                f"found {tensor.tolist()} kg·m² on a body of mass 0; expected a zero "
                "tensor (a massless body has no inertia)"
            )
        )
    if scale == 0.0:
        return None  # a point mass
    u00, u01, u02, u10, u11, u12, u20, u21, u22 = (x / scale for x in flat)  # ≤ 1: no overflow near the float range
    if max(abs(u01 - u10), abs(u02 - u20), abs(u12 - u21)) > INERTIA_RTOL:
        return f"found a non-symmetric tensor {tensor.tolist()}; expected a symmetric one"
    symmetric = (u00, 0.5 * (u01 + u10), 0.5 * (u02 + u20), u11, 0.5 * (u12 + u21), u22)
    if _gershgorin_valid(*symmetric):
        return None
    xx, xy, xz, yy, yz, zz = symmetric
    a, b, c = np.linalg.eigvalsh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
    principal = [float(scale * a), float(scale * b), float(scale * c)]
    if a < -INERTIA_RTOL:
        return (
            f"found principal moments {principal} kg·m²; expected a positive semi-definite tensor "
            "(principal moments ≥ 0)"
        )
    if a + b < c - INERTIA_RTOL:
        return f"found principal moments {principal} kg·m²; expected the triangle inequality I1 + I2 ≥ I3"
    return None


def _gershgorin_valid(xx: float, xy: float, xz: float, yy: float, yz: float, zz: float) -> bool:
    """True when Gershgorin's discs prove a symmetric 3 × 3 tensor (entries ≤ 1) positive
    semi-definite with I1 + I2 ≥ I3, without its eigenvalues: every principal moment lies in
    some [T_ii - r_i, T_ii + r_i], r_i the sum of row i's |off-diagonal| entries, so min(T_ii - r_i)
    ≥ 0 and trace - 2·max(T_ii + r_i) ≥ 0 suffice (exact for a diagonal tensor). False leaves
    the decision to the eigenvalues; the bounds' round-off (~1e-16) is far inside INERTIA_RTOL.

    Args:
      xx, xy, xz, yy, yz, zz: the tensor's upper triangle.
    """
    rx, ry, rz = abs(xy) + abs(xz), abs(xy) + abs(yz), abs(xz) + abs(yz)
    lowest = min(xx - rx, yy - ry, zz - rz)
    highest = max(xx + rx, yy + ry, zz + rz)
    return lowest >= 0.0 and xx + yy + zz - 2.0 * highest >= 0.0


def check_inertia(mass: float, tensor: np.ndarray, *, where: str) -> None:
    """ModelError unless `mass` ≥ 0 is finite and `tensor` obeys :func:`inertia_problem`'s rule.

    Args:
      mass: kg.
      tensor: (3, 3) kg·m² about the COM.
      where: the caller, for the message.
    """
    number("mass", mass, where=where, low=0.0)
    problem = inertia_problem(mass, tensor)
    if problem:
        raise ModelError(f"{where}: `inertia`: {problem}")
