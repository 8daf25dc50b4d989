"""Linearised free subsystem and its natural modes (DESIGN §4, `rfemb modes`).

About an equilibrium of the free joints (q'_f = 0, the driven joints at their pose and
speed at time t, zero driven acceleration) the free dynamics linearise to

    M δq'' + C δq' + K δq = 0,   K = -∂(Q_f - F_f)/∂q_f,   C = -∂(Q_f - F_f)/∂q'_f,

so K holds the SDE springs plus gravity's (and, for a moving robot, centrifugal)
stiffness, C the SDE dampers plus gyroscopic terms. With the driven accelerations q''_d as
inputs and the tip and SDE angles as outputs this is the state-space model of
:func:`state_space`; for a beam that is a uniform straight cantilever,
:func:`uniform_cantilever` recovers its EI and ρA and :func:`euler_bernoulli_hz` gives the
continuous beam's frequencies to compare with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rfemb.dynamics import LinearModel, frame_position, orientations, positions
from rfemb.model import Model

__all__ = [
    "Modes",
    "StateSpace",
    "Cantilever",
    "natural_modes",
    "state_space",
    "frame_jacobian",
    "uniform_cantilever",
    "euler_bernoulli_hz",
]


MODE_KINDS = ("oscillatory", "overdamped", "rigid", "unstable")
"""What :attr:`Modes.kinds` calls a mode: a damped oscillation (ζ < 1), an overdamped one
(ζ ≥ 1, real decaying eigenvalues), a rigid-body mode (ω = 0: a free joint without a
spring) or an unstable one (a negative stiffness eigenvalue, or a growing eigenvalue)."""


@dataclass(frozen=True, eq=False)
class Modes:
    """Natural modes, ascending in frequency.

    Attributes:
      frequencies_hz: (nf,) undamped natural frequencies, ≥ 0 (0 for a rigid or statically
        unstable mode).  periods_s: (nf,) their inverses (inf where the frequency is 0).
      damping_ratios: (nf,) from the damped eigenproblem (≥ 1: overdamped; < 0: a growing
        oscillation); nan exactly where no ratio exists (a rigid mode, a non-oscillating
        unstable one).
      shapes: (nf, nf) mass-normalised undamped mode shapes, one per column.
      kinds: (nf,) one of :data:`MODE_KINDS` per mode.
    """

    frequencies_hz: np.ndarray
    periods_s: np.ndarray
    damping_ratios: np.ndarray
    shapes: np.ndarray
    kinds: tuple[str, ...] = ()


def natural_modes(linear: LinearModel) -> Modes:
    """Undamped frequencies (from K, M) and damping ratios (from the damped eigenproblem).

    Damped eigenvalues λ come in complex pairs (ω = |λ|, ζ = -Re λ/|λ|) or, for
    overdamped modes, in real pairs λ1, λ2 (ω = √(λ1 λ2), ζ = -(λ1 + λ2)/(2ω)); real
    ones are paired in order of magnitude. Both lists are sorted by ω and matched by rank.
    A rigid-body mode (a free robot joint without a spring) has ω = 0 and ζ = nan; a mode
    with a negative stiffness eigenvalue or a growing damped eigenvalue is "unstable"
    (:attr:`Modes.kinds`), never a nan frequency.
    """
    from scipy.linalg import eig, eigh  # imported here: SciPy's linear algebra costs ~0.15 s at start-up

    K = 0.5 * (linear.K + linear.K.T)
    w2, shapes = eigh(K, linear.M)
    omega = np.sqrt(np.clip(w2, 0.0, None))
    nf = omega.size
    Minv = np.linalg.inv(linear.M)
    A = np.block([[np.zeros((nf, nf)), np.eye(nf)], [-Minv @ linear.K, -Minv @ linear.C]])
    lam = eig(A, right=False)
    scale = np.abs(lam).max()
    real = np.abs(lam.imag) <= 1e-9 * scale
    if real.any():  # their eigenvectors tell which two belong to one mode
        lam, vectors = eig(A)
        real = np.abs(lam.imag) <= 1e-9 * scale
        owner = np.argmax(np.abs(shapes.T @ linear.M @ vectors[:nf, real].real), axis=0)
    complex_ = lam[lam.imag > 1e-9 * scale]
    pairs = [(abs(z), -z.real / abs(z), z.real > 1e-9 * scale) for z in complex_]
    if real.any():
        pairs += [_real_pair(l1, l2, 1e-9 * scale) for l1, l2 in _paired(lam[real].real, owner)]
    pairs.sort(key=lambda pair: pair[0])
    zeta = np.array([z for _, z, _ in pairs][:nf])
    growing = [g for _, _, g in pairs][:nf]
    tiny = 1e-10 * max(np.abs(w2).max(initial=0.0), 1e-300)
    kinds = tuple(_kind(w2[i], zeta[i], growing[i], tiny) for i in range(nf))
    freq = omega / (2 * np.pi)
    with np.errstate(divide="ignore"):
        periods = 1.0 / freq
    return Modes(freq, periods, zeta, shapes, kinds)


def _paired(values: np.ndarray, owner: np.ndarray) -> list[tuple[float, float]]:
    """Real damped eigenvalues (1/s) in pairs (l1 ≥ l2): two whose eigenvectors lie closest to
    the same undamped mode (`owner`, its index per value) form one pair; any left over pair
    in order of value."""
    pairs, left = [], []
    for mode in np.unique(owner):
        mine = sorted(values[owner == mode], reverse=True)
        pairs += list(zip(mine[0:-1:2], mine[1::2]))
        left += mine[len(mine) - len(mine) % 2 :]
    left.sort(reverse=True)
    return pairs + list(zip(left[0::2], left[1::2]))


def _real_pair(l1: float, l2: float, tiny: float) -> tuple[float, float, bool]:
    """(sort key, ζ or nan, growing) of a mode with real damped eigenvalues l1 ≥ l2 (1/s).

    Both decaying: overdamped, ω = √(λ1 λ2), ζ = -(λ1 + λ2)/(2ω) ≥ 1. One zero (|λ| ≤ `tiny`):
    a rigid mode, ω = 0, no ζ. One growing: statically unstable (λ1 λ2 = k < 0), no ζ, the key
    -√|λ1 λ2| sorts it first, as its ω² < 0 does among the undamped modes.
    """
    if l1 > tiny:
        return -math.sqrt(abs(l1 * l2)), math.nan, True
    if l1 >= -tiny:
        return 0.0, math.nan, False
    w = math.sqrt(l1 * l2)
    return w, -(l1 + l2) / (2 * w), False


def _kind(w2: float, zeta: float, growing: bool, tiny: float) -> str:
    """The :data:`MODE_KINDS` entry of a mode of undamped ω² `w2` (1/s²) matched with damping
    ratio `zeta` and a `growing` damped eigenvalue; |ω²| ≤ `tiny` counts as zero."""
    if w2 < -tiny or growing:
        return "unstable"
    if w2 <= tiny:
        return "rigid"
    return "overdamped" if zeta >= 1.0 else "oscillatory"


@dataclass(frozen=True, eq=False)
class StateSpace:
    """Linearised free subsystem as x' = A x + B u, y = C x + D u (deviations from equilibrium).

    x = (δq_f, δq'_f) (2nf,) rad, rad/s;  u = q''_d (k,) driven accelerations, rad/s² (m/s²);
    y = (δ tip x, y, z in m; δq_f in rad) (3 + nf,), the tip moved by the beam's deflection
    alone (the driven joints held at the pose).

    Attributes:
      A: (2nf, 2nf) [[0, I], [-M⁻¹K, -M⁻¹C]].  B: (2nf, k) [[0], [-M⁻¹M_fd]].
      C: (3 + nf, 2nf) [[J_tip, 0], [I, 0]], J_tip the tip Jacobian at the equilibrium.
      D: (3 + nf, k) zeros.  inputs, outputs: names ("qdd1", ..., "tip_x", ..., "q4", ...).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]


def frame_jacobian(model: Model, q: np.ndarray, joints, frame: str, *, step: float = 1e-7) -> np.ndarray:
    """(3, len(joints)) m/rad: ∂(frame position)/∂q_j at q (n,), by central differences.

    Positions are smooth in q, so the error is O(step²) relative (~1e-14 for a metre-sized
    arm), below round-off of the differences (~1e-9 relative).
    """
    joints = np.asarray(joints, dtype=np.intp)
    probes = np.repeat(np.asarray(q, dtype=float)[None, :], 2 * joints.size, axis=0)
    probes[np.arange(joints.size), joints] += step
    probes[joints.size + np.arange(joints.size), joints] -= step
    p = frame_position(model, probes, frame)
    return ((p[: joints.size] - p[joints.size :]) / (2 * step)).T


def state_space(linear: LinearModel, model: Model, frame: str = "tip") -> StateSpace:
    """State-space form of `linear` with the driven accelerations in, tip and SDE angles out.

    Args:
      linear: from :func:`linearize` (its `M_fd` is required).  model: the same tree.
      frame: the tip frame whose position is an output.
    """
    if linear.M_fd is None:
        raise ValueError("state_space needs a LinearModel from linearize (with its M_fd block)")
    nf, k = linear.M_fd.shape
    Minv = np.linalg.inv(linear.M)
    A = np.block([[np.zeros((nf, nf)), np.eye(nf)], [-Minv @ linear.K, -Minv @ linear.C]])
    B = np.vstack([np.zeros((nf, k)), -Minv @ linear.M_fd])
    J = frame_jacobian(model, linear.q, linear.free, frame)
    C = np.block([[J, np.zeros((3, nf))], [np.eye(nf), np.zeros((nf, nf))]])
    inputs = tuple(f"qdd{j + 1}" for j in linear.driven)
    outputs = ("tip_x", "tip_y", "tip_z") + tuple(f"q{j + 1}" for j in linear.free)
    return StateSpace(A, B, C, np.zeros((3 + nf, k)), inputs, outputs)


@dataclass(frozen=True)
class Cantilever:
    """A uniform straight cantilever, as the continuous beam an RFE chain discretises.

    Attributes:
      length: m, clamp to tip.  sections: m, number of SDEs along it.  spacing: Δ = L/m, m.
      EI: N·m², = k·Δ (SDE bending stiffness times section length).
      mass_per_length: ρA, kg/m, = mass beyond the first SDE / (L - Δ/2).
      planes: 1 (planar SDEs) or 2 (Cardan SDEs: two bending planes, equal stiffness).
    """

    length: float
    sections: int
    spacing: float
    EI: float
    mass_per_length: float
    planes: int


def uniform_cantilever(model: Model, free, frame: str, *, rtol: float = 1e-6) -> Cantilever | None:
    """The uniform straight cantilever the free joints form, or None if they do not.

    Recognised: a chain of revolute SDEs (one, or a Cardan pair, per location) on a
    straight line at q = 0, equally spaced by Δ with the first Δ/2 from the clamp
    (Kruszewski's layout), all with one stiffness k, bending axes across the beam, the
    mass beyond each SDE ρA·Δ (ρA·Δ/2 for the last, free-end piece), and `frame` at the
    free end L = m·Δ from the clamp. Checks hold to `rtol` relative.
    """
    free = np.asarray(free, dtype=np.intp)
    if free.size == 0 or not model.is_revolute[free].all() or model.frames[frame][0] != free[-1]:
        return None
    if np.any(model.parent[free[1:]] != free[:-1]):
        return None
    k = model.stiffness[free]
    if not (k[0] > 0 and np.allclose(k, k[0], rtol=rtol, atol=0)):
        return None
    zero = np.zeros(model.n)
    T, T_parent = orientations(model, zero)
    points = positions(model, zero, T, T_parent)[0][free]
    axes = np.einsum("kab,kb->ka", T_parent[free], model.axis[free])
    new = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > rtol])
    m = int(new.sum())
    planes = free.size // m
    if (
        planes not in (1, 2)
        or free.size != m * planes
        or not np.array_equal(np.flatnonzero(new), np.arange(m) * planes)
    ):
        return None
    sites = points[new]
    tip = frame_position(model, zero, frame)
    reach = float(np.linalg.norm(tip - sites[0]))
    d = (tip - sites[0]) / reach
    spacing = reach / (m - 0.5)
    along = (sites - sites[0]) @ d
    off_line = np.linalg.norm(sites - sites[0] - np.outer(along, d), axis=1)
    masses = model.mass[free].reshape(m, planes).sum(axis=1)
    rho_a = masses.sum() / (reach)
    expected = rho_a * spacing * np.where(np.arange(m) == m - 1, 0.5, 1.0)
    scale = rtol * reach
    if (
        off_line.max() > scale
        or np.abs(along - spacing * np.arange(m)).max() > scale
        or np.abs(axes @ d).max() > rtol
        or not np.allclose(masses, expected, rtol=rtol, atol=0)
    ):
        return None
    return Cantilever(m * spacing, m, spacing, float(k[0] * spacing), float(rho_a), planes)


def cantilever_roots(count: int) -> np.ndarray:
    """The first `count` roots βL of cos(βL)·cosh(βL) = -1 (clamped-free beam).

    Newton's method on cos x + 1/cosh x (the same roots, no overflow) from (n - 1/2)π, each root's start within
    0.31 of it, to round-off (no scipy.optimize import at start-up).
    """
    roots = []
    for n in range(1, count + 1):
        x = (n - 0.5) * math.pi
        for _ in range(50):
            step = (math.cos(x) + 1.0 / math.cosh(x)) / (-math.sin(x) - math.tanh(x) / math.cosh(x))
            x -= step
            if abs(step) <= 1e-15 * x:
                break
        roots.append(x)
    return np.array(roots)


def euler_bernoulli_hz(beam: Cantilever, count: int) -> np.ndarray:
    """The first `count` Euler–Bernoulli cantilever frequencies, Hz, ascending.

    f_n = (β_n L)² / (2π L²) · √(EI/ρA); with two bending planes every value appears twice
    (one per plane), so the list lines up with the model's ascending frequencies.
    """
    roots = cantilever_roots(math.ceil(count / beam.planes))
    f = roots**2 / (2.0 * math.pi * beam.length**2) * math.sqrt(beam.EI / beam.mass_per_length)
    return np.repeat(f, beam.planes)[:count]
