"""Robot logs: joint motion and torques sampled by a robot controller, and drives made from them.

The format is that of the Franka Emika Panda logs of the panda-strip measurements (Mamedov
et al., ICRA 2023, arXiv 2210.00578, their public `beam_handling` repository): a CSV file,
plain or compressed (``.csv``, ``.csv.xz``, ``.csv.gz``, ``.csv.bz2``), one header line of
comma-separated names (spaces around them are ignored), one row per controller sample:

* ``duration``: a millisecond counter; t = 1e-3 · (duration - duration of the first row) s;
  it must increase (a missed sample is a gap, kept as it is);
* ``q[i]``, ``q_d[i]``: measured and commanded joint positions, rad (i = 0 .. k-1);
* ``dq[i]``, ``dq_d[i]``: measured and commanded joint speeds, rad/s;
* ``tau_J[i]``: measured joint torques, N·m;
* ``tau_ext_hat_filtered[i]``: the controller's estimate of the external joint torques, N·m.

Other columns (``success rate``) are ignored. An empty or truncated row, a non-numeric or
non-finite value, a missing column or a non-increasing counter is a
:class:`rfemb.ModelError` naming the file, the row (1 = the first row after the header)
and the column.

:func:`log_drives` turns the logged motion into exact drives (:class:`rfemb.model.Piecewise`):
over the motion, a cubic least-squares spline (C², knots every `knot_spacing` s) fitted to
the logged positions and speeds, at rest (q' = 0) at both ends; held before and after.
"""

from __future__ import annotations

import bz2
import gzip
import lzma
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rfemb._errors import ModelError
from rfemb._validate import number
from rfemb.io._files import atomic_write
from rfemb.model import Locked, Piecewise

__all__ = ["RobotLog", "read_robot_log", "write_robot_log", "log_drives", "motion_span", "SIGNALS", "MOVING_SPEED"]

LOG_SETTLE = 6.0
"""s at rest after the stop in a written robot log (`rfemb replay`'s metric needs 5.1 s)."""

SIGNALS = ("commanded", "measured")
"""The joint positions a drive follows: ``q_d`` (commanded) or ``q`` (measured)."""

MOVING_SPEED = 1e-6
"""rad/s: a sample with any |dq_d| above this is part of the commanded motion."""

_GROUPS = {"q": "q", "q_d": "q_d", "dq": "dq", "dq_d": "dq_d", "tau_J": "tau_J", "tau_ext": "tau_ext_hat_filtered"}
_OPENERS = {".xz": lzma.open, ".gz": gzip.open, ".bz2": bz2.open}


@dataclass(frozen=True, eq=False)
class RobotLog:
    """A robot log read by :func:`read_robot_log`: N samples of k joints.

    Attributes:
      name: the file's name without ``.csv`` and compression suffixes.
      path: the file.
      t: (N,) s, from 0 (the first row) on, increasing, on the log's own time base.
      q, q_d: (N, k) rad, measured and commanded positions.
      dq, dq_d: (N, k) rad/s, measured and commanded speeds.
      tau_J: (N, k) N·m, measured joint torques.
      tau_ext: (N, k) N·m, the controller's estimate of the external joint torques.
    """

    name: str
    path: Path
    t: np.ndarray
    q: np.ndarray
    q_d: np.ndarray
    dq: np.ndarray
    dq_d: np.ndarray
    tau_J: np.ndarray
    tau_ext: np.ndarray

    @property
    def joints(self) -> int:
        """k, the number of joints."""
        return self.q.shape[1]

    @property
    def t_stop(self) -> float | None:
        """s, the last sample with any |dq_d| > :data:`MOVING_SPEED`; None when the robot is never commanded to move."""
        span = motion_span(self)
        return None if span is None else float(self.t[span[1] - 1])


def read_robot_log(path) -> RobotLog:
    """The robot log in file `path` (format in the module docstring).

    Raises:
      ModelError: the file cannot be read, or a row, a column or the counter is bad (named).
    """
    path = Path(path)
    lines = _lines(path)
    if not lines or not lines[0].strip():
        raise ModelError(f"{path}: empty robot log; expected a header line and rows")
    header = [name.strip() for name in lines[0].split(",")]
    columns = _columns(path, header)
    rows = lines[1:]
    while rows and not rows[-1].strip():  # trailing newlines
        rows.pop()
    if not rows:
        raise ModelError(f"{path}: no rows after the header; expected samples")
    data = _numbers(path, header, rows)
    duration = data[:, header.index("duration")]
    steps = np.flatnonzero(np.diff(duration) <= 0.0)
    if steps.size:
        row = int(steps[0]) + 2
        raise ModelError(
            f"{path}: row {row}: duration {duration[row - 1]:g} after {duration[row - 2]:g}; "
            "expected an increasing counter"
        )
    fields = {key: data[:, idx] for key, idx in columns.items()}
    name = path.name.split(".csv")[0]
    return RobotLog(name=name, path=path, t=1e-3 * (duration - duration[0]), **fields)


def _lines(path: Path) -> list[str]:
    opener = _OPENERS.get(path.suffix.lower(), open)
    try:
        with opener(path, "rt", encoding="utf-8", newline="") as fh:
            return fh.read().splitlines()
    except (OSError, EOFError, lzma.LZMAError, UnicodeDecodeError) as err:
        raise ModelError(f"{path}: cannot read the robot log ({getattr(err, 'strerror', None) or err})") from None


def _columns(path: Path, header: list[str]) -> dict[str, list[int]]:
    """Column indices of every group of :data:`_GROUPS` (k each, in joint order) in `header`."""
    if "duration" not in header:
        raise ModelError(
            f"{path}: no `duration` column; expected the header of a robot log (found {', '.join(header)})"
        )
    k = 0
    while f"q[{k}]" in header:
        k += 1
    if k == 0:
        raise ModelError(f"{path}: no `q[0]` column; expected joint columns q[0], q[1], ...")
    columns = {}
    for key, prefix in _GROUPS.items():
        names = [f"{prefix}[{i}]" for i in range(k)]
        missing = [n for n in names if n not in header]
        if missing:
            raise ModelError(f"{path}: no `{missing[0]}` column; expected {prefix}[0..{k - 1}] as for q")
        columns[key] = [header.index(n) for n in names]
    return columns


def _numbers(path: Path, header: list[str], rows: list[str]) -> np.ndarray:
    """(N, columns) floats; a row of the wrong length or a bad value is a ModelError naming it."""
    width = len(header)
    for i, row in enumerate(rows):
        count = row.count(",") + 1
        if count != width:
            raise ModelError(
                f"{path}: row {i + 1} has {count if row.strip() else 0} values; expected {width} "
                f"(an empty or truncated row?)"
            )
    try:
        data = np.loadtxt(rows, delimiter=",", ndmin=2)
    except ValueError:
        data = None
    if data is None or not np.isfinite(data).all():
        raise _bad_value(path, header, rows)
    return data


def _bad_value(path: Path, header: list[str], rows: list[str]) -> ModelError:
    """The error naming the first non-numeric or non-finite value."""
    for i, row in enumerate(rows):
        for j, text in enumerate(row.split(",")):
            try:
                value = float(text)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                return ModelError(
                    f"{path}: row {i + 1}, column `{header[j]}`: found {text.strip()!r}; expected a finite number"
                )
    raise AssertionError("no bad value found")  # pragma: no cover


def motion_span(log: RobotLog) -> tuple[int, int] | None:
    """(first, end) sample indices of the commanded motion: samples first..end-1 have some
    |dq_d| > :data:`MOVING_SPEED`; None when no sample has."""
    moving = np.flatnonzero(np.abs(log.dq_d).max(axis=1) > MOVING_SPEED)
    if moving.size == 0:
        return None
    return int(moving[0]), int(moving[-1]) + 1


def log_drives(
    log: RobotLog, *, signal: str = "commanded", knot_spacing: float = 0.01, margin: float = 0.0
) -> list[Locked | Piecewise]:
    """One drive per joint of `log`, following its positions exactly in q, q', q''.

    Before the motion (:func:`motion_span`) every joint is held at its first sample; over it
    a cubic least-squares spline with knots every `knot_spacing` s is fitted to the
    positions and speeds (speeds weighted by `knot_spacing`, so both count alike), at rest
    at both ends; from its end on, the joint is held where the spline ends.

    Args:
      log: the robot log.
      signal: "commanded" (q_d, dq_d) or "measured" (q, dq), see :data:`SIGNALS`.
      knot_spacing: s, > 0, the spline's knot spacing (the logs' commanded accelerations
        are piecewise constant on 10 ms).
      margin: s, ≥ 0, added at both ends of the motion (the measured motion lags the command).

    Returns:
      k drives: :class:`Locked` at the first sample when the log has no motion, else
      :class:`Piecewise`.
    """
    if signal not in SIGNALS:
        raise ModelError(f"log_drives: `signal` must be one of {', '.join(SIGNALS)}, got {signal!r}")
    number("knot_spacing", knot_spacing, where="log_drives", low=0.0, strict=True)
    number("margin", margin, where="log_drives", low=0.0)
    q, dq = (log.q_d, log.dq_d) if signal == "commanded" else (log.q, log.dq)
    span = motion_span(log)
    if span is None:
        return [Locked(float(v)) for v in q[0]]
    t0 = max(log.t[max(span[0] - 1, 0)] - margin, 0.0)
    t1 = min(log.t[min(span[1], log.t.size - 1)] + margin, log.t[-1])
    if t1 - t0 < 2.0 * knot_spacing:
        raise ModelError(f"{log.path}: the motion lasts {t1 - t0:g} s; expected at least 2 knot spacings")
    inside = (log.t >= t0) & (log.t <= t1)
    basis = _spline_basis(t0, t1, knot_spacing, log.t[inside])
    a = np.vstack([basis.values, knot_spacing * basis.slopes])
    b = np.vstack([q[inside], knot_spacing * dq[inside]])
    coef = np.linalg.solve(a.T @ a, a.T @ b)  # (nb, k): the normal equations, well conditioned for B-splines
    return [_fitted_drive(basis, coef[:, j], q[inside, j], dq[inside, j]) for j in range(log.joints)]


@dataclass(frozen=True)
class _Basis:
    """A cubic B-spline basis on [t0, t1] with q'(t0) = q'(t1) = 0 built in."""

    knots: np.ndarray
    values: np.ndarray  # (M, nb) basis values at the samples
    slopes: np.ndarray  # (M, nb) their time derivatives, 1/s
    reduce: np.ndarray  # (nb + 2, nb): full coefficients = reduce @ reduced ones


def _spline_basis(t0: float, t1: float, spacing: float, t: np.ndarray) -> _Basis:
    from scipy.interpolate import BSpline

    pieces = max(round((t1 - t0) / spacing), 2)
    breaks = np.linspace(t0, t1, pieces + 1)
    knots = np.concatenate([[t0] * 3, breaks, [t1] * 3])
    n = knots.size - 4
    eye = np.eye(n)
    values = BSpline(knots, eye, 3)(t)
    slopes = BSpline(knots, eye, 3).derivative()(t)
    reduce = np.zeros((n, n - 2))  # c0 = c1 and c[n-2] = c[n-1]: zero slope at both ends
    reduce[0, 0] = 1.0
    reduce[1 : n - 1] = np.eye(n - 2)
    reduce[n - 1, n - 3] = 1.0
    return _Basis(knots, values @ reduce, slopes @ reduce, reduce)


def _fitted_drive(basis: _Basis, coef: np.ndarray, q: np.ndarray, dq: np.ndarray) -> Locked | Piecewise:
    """The drive of one joint: spline coefficients `coef` (nb,) fitted to samples q, dq (M,)."""
    from scipy.interpolate import BSpline, PPoly

    if np.ptp(q) == 0.0 and not dq.any():
        return Locked(float(q[0]))
    pp = PPoly.from_spline(BSpline(basis.knots, basis.reduce @ coef, 3))
    x, c = pp.x[3:-3], pp.c[:, 3:-3]  # the pieces inside [t0, t1]
    if x[0] > 0.0:  # held at q(t0) from t = 0
        x = np.concatenate([[0.0], x])
        c = np.hstack([np.array([[0.0], [0.0], [0.0], [c[-1, 0]]]), c])
    return Piecewise.polynomial(x, c)


def write_robot_log(path: Path, case, rate: float) -> None:
    """A motion as a robot log in the format :func:`read_robot_log` reads (and so `rfemb replay`).

    Every driven joint of `case` in model order but a locked clamp, commanded = "measured" motion, zero torques,
    from t = 0 to :data:`LOG_SETTLE` s after the stop (or to t_end) at `rate` Hz; written atomically.

    Args:
      path: the file (.csv).
      case: a :class:`rfemb.analysis.Scenario` (e.g. a plan's).
      rate: Hz, the sampling rate.
    """
    clamp = case.gripper_joint if isinstance(case.drives.get(case.gripper_joint), Locked) else None
    joints = [j for j in sorted(case.drives) if j != clamp]  # a locked clamp holding the beam is no robot joint
    t = np.arange(0.0, max(case.t_end, case.t_stop + LOG_SETTLE), 1.0 / rate)
    motion = [case.drives[j](t) for j in joints]
    q, dq = (np.stack([np.broadcast_to(m[n], t.shape) for m in motion], axis=1) for n in (0, 1))
    k = len(joints)
    names = [f"{group}[{i}]" for group in ("q", "q_d", "dq", "dq_d", "tau_J", "tau_ext_hat_filtered") for i in range(k)]
    zero = np.zeros_like(q)
    table = np.hstack([1e3 * t[:, None], q, q, dq, dq, zero, zero])
    with atomic_write(path) as fh:
        fh.write(",".join(["duration", *names]) + "\n")
        for row in table:
            fh.write(",".join(repr(float(v)) for v in row) + "\n")
