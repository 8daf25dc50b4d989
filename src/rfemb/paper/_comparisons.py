"""Studies of the planar beam: convergence in the discretisation, classical vs modified RFE.

* :func:`classical_vs_modified` — the paper's claim that the modified RFE method shrinks
  the matrices and the computing time: the same planar beam with classical six-DOF SDEs
  and with the modified (bending-only) ones; coordinates, matrix sizes, the first three
  in-plane bending frequencies against Euler-Bernoulli, wall time of the same simulation
  and the residual tip range.
* :func:`discretisation_study` — the modified planar beam from physics cut into 10, 20,
  40 sections: residual at a fixed braking length and the best braking length near it
  (by :func:`rfemb.analysis.optimize_braking`, or by batched sweeps).

Definitions used by both:

* Frequencies are those of ``rfemb modes`` (DESIGN §4): undamped natural frequencies of
  the free subsystem linearised about its static equilibrium at the final pose (robot
  stopped, gravity included). Euler-Bernoulli: clamped-free cantilever,
  f_n = (β_n L)²/(2π L²)·√(EI/ρA) (roots β_n L from :func:`rfemb.analysis.cantilever_roots`),
  with the beam of :data:`rfemb.paper._scenarios.PLANAR_BEAM`.
* In-plane bending modes of a classical beam: the linearised problem splits exactly (by
  the mirror symmetry about the plane of motion) into in-plane coordinates (axial,
  in-plane shear, in-plane bending) and out-of-plane ones (shear across the plane, torsion,
  out-of-plane bending); the in-plane block is solved alone (its coupling to the other one
  is checked to vanish), and among its modes the bending ones are those whose strain
  energy sits mostly (> 50 %) in the in-plane bending springs, the others being axial and
  shear modes. Every mode of the full problem is also labelled by the SDE group holding
  most of its strain energy (bending, torsion, axial, shear).
* Residual tip range: ``Scenario.residual`` (:func:`rfemb.analysis.residual_vibration`
  over ``Scenario.window``, DESIGN §3), in mm here.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh

from rfemb._errors import FallbackWarning, ModelError
from rfemb.analysis import Scenario, braking_sweep, cantilever_roots, optimize_braking
from rfemb.dynamics import linearize
from rfemb.paper._scenarios import PLANAR_BEAM, planar

__all__ = [
    "VariantResult",
    "ComparisonResult",
    "DiscretisationCase",
    "classical_vs_modified",
    "discretisation_study",
    "euler_bernoulli_frequencies",
    "inplane_bending_frequencies",
    "mode_groups",
    "discretisation_table",
]

_GROUPS = {
    "axial": "axial",
    "shear1": "shear",
    "shear2": "shear",
    "torsion": "torsion",
    "bend1": "bending",
    "bend2": "bending",
}


def euler_bernoulli_frequencies(
    count: int = 3,
    *,
    EI: float = PLANAR_BEAM["EI"],
    mass_per_length: float = PLANAR_BEAM["mass_per_length"],
    length: float = PLANAR_BEAM["length"],
) -> np.ndarray:
    """(count,) Hz, the first cantilever bending frequencies (EI N·m², ρA kg/m, L m)."""
    if not isinstance(count, (int, np.integer)) or isinstance(count, bool) or count < 1:
        raise ModelError(f"`count` must be an integer ≥ 1, got {count!r}")
    return cantilever_roots(count) ** 2 / (2.0 * math.pi * length**2) * math.sqrt(EI / mass_per_length)


def _linear_problem(scenario: Scenario):
    """(K, M, free) of the free subsystem linearised at the final pose (t_end, robot stopped)."""
    linear = linearize(scenario.system, scenario.t_end)
    return 0.5 * (linear.K + linear.K.T), 0.5 * (linear.M + linear.M.T), scenario.system.free, linear


def _strain_shares(model, free, shapes, groups):
    """(len(groups), modes) share of each mode's SDE strain energy k_i v_i² per joint group."""
    k = model.stiffness[free][:, None]
    energy = k * shapes**2
    total = energy.sum(axis=0)
    where = {int(j): r for r, j in enumerate(free)}
    return np.array([energy[[where[int(j)] for j in g]].sum(axis=0) / total for g in groups])


def inplane_bending_frequencies(
    scenario: Scenario, count: int = 3, *, normal=(0.0, 0.0, 1.0), coupling_tol: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """The first `count` in-plane bending frequencies (Hz) of a planar scenario's beam.

    The free coordinates are split into in-plane ones (prismatic joints with axes in the
    plane, revolute joints about its `normal`, at q = 0) and the others. If the two blocks
    of the linearised K and M are coupled by less than `coupling_tol` (relative to their
    largest entries) the in-plane block is solved alone, else the full problem is; the
    bending modes are those with > 50 % of their strain energy in the beam's "bend1"
    (in-plane bending) springs.

    Returns:
      (frequencies (count,), bending strain-energy shares (count,)).
    """
    if scenario.beam is None:
        raise ModelError("the scenario does not record its beam's SDE joints")
    model = scenario.model
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    K, M, free, _ = _linear_problem(scenario)
    along = np.abs(model.axis[free] @ n)
    inplane = np.where(model.is_revolute[free], along > 1 - 1e-9, along < 1e-9)
    P, O = np.flatnonzero(inplane), np.flatnonzero(~inplane)
    coupling = max(
        np.abs(K[np.ix_(P, O)]).max(initial=0.0) / np.abs(K).max(),
        np.abs(M[np.ix_(P, O)]).max(initial=0.0) / np.abs(M).max(),
    )
    keep = P if coupling < coupling_tol else np.arange(free.size)
    w2, shapes = eigh(K[np.ix_(keep, keep)], M[np.ix_(keep, keep)])
    share = _strain_shares(model, free[keep], shapes, [scenario.beam.joints_of("bend1")])[0]
    bending = np.flatnonzero(share > 0.5)[:count]
    if bending.size < count:
        raise ModelError(f"found only {bending.size} in-plane bending modes, {count} asked")
    return np.sqrt(np.clip(w2[bending], 0.0, None)) / (2.0 * math.pi), share[bending]


def mode_groups(scenario: Scenario, count: int | None = None) -> list[tuple[float, str, float]]:
    """Every mode of the linearised free subsystem (lowest `count`): (Hz, dominant SDE group,
    its strain-energy share); groups "bending", "torsion", "axial", "shear"."""
    if scenario.beam is None:
        raise ModelError("the scenario does not record its beam's SDE joints")
    K, M, free, _ = _linear_problem(scenario)
    w2, shapes = eigh(K, M)
    beam = scenario.beam
    names = sorted(set(_GROUPS[d] for d in beam.dofs))
    groups = [np.concatenate([beam.joints_of(d) for d in beam.dofs if _GROUPS[d] == g]) for g in names]
    share = _strain_shares(scenario.model, free, shapes, groups)
    top = share.argmax(axis=0)
    f = np.sqrt(np.clip(w2, 0.0, None)) / (2.0 * math.pi)
    rows = [(float(f[i]), names[top[i]], float(share[top[i], i])) for i in range(f.size)]
    return rows[:count] if count is not None else rows


@dataclass(frozen=True)
class VariantResult:
    """One RFE variant of the planar scenario.

    Attributes:
      rfe: "modified" or "classical".  inertia: "printed" (the paper's element data),
        "thin-rod" or "solid".  coordinates: n.  free: nf (SDE coordinates).
      mass_matrix: (n, n) shape of M.  free_mass_matrix: (nf, nf) shape of M_ff.
      frequencies_hz: (3,) first in-plane bending frequencies.  bending_share: (3,) their
        strain energy in the in-plane bending springs.  eb_error: (3,) relative to
        Euler-Bernoulli.  first_other_hz: group -> lowest frequency of the modes dominated
        by that group (out-of-plane bending counted under "bending" too).
      build_s, simulate_s, wall_time_s: s, best of the timed repeats: model build,
        ``Scenario.simulate()``, and build + simulate + residual metric.
      method, fallback: integrator used and why it fell back (None: none).
      residual_tip_range_mm: mm.  residual_joint_range_mrad: first SDE's in-plane bending.
    """

    rfe: str
    inertia: str
    coordinates: int
    free: int
    mass_matrix: tuple[int, int]
    free_mass_matrix: tuple[int, int]
    frequencies_hz: np.ndarray
    bending_share: np.ndarray
    eb_error: np.ndarray
    first_other_hz: dict
    build_s: float
    simulate_s: float
    wall_time_s: float
    method: str
    fallback: str | None
    residual_tip_range_mm: float
    residual_joint_range_mrad: float


@dataclass(frozen=True)
class ComparisonResult:
    """Classical versus modified RFE, the same planar simulation.

    Attributes:
      modified, classical: :class:`VariantResult`.  reference: the modified beam with the
        classical beam's "solid" inertia (separates the inertia's share of the difference).
      euler_bernoulli_hz: (3,).  braking_time, damping: the simulated case.
      residual_difference_mm: classical - modified.  residual_difference_rel: / modified.
      frequency_difference_rel: (3,) classical / modified - 1.
      time_ratio: classical / modified simulate time.
    """

    modified: VariantResult
    classical: VariantResult
    reference: VariantResult
    euler_bernoulli_hz: np.ndarray
    braking_time: float
    damping: float
    residual_difference_mm: float
    residual_difference_rel: float
    frequency_difference_rel: np.ndarray
    time_ratio: float

    def table(self) -> str:
        """Markdown table of the comparison."""
        rows = [self.modified, self.reference, self.classical]
        head = ["", *(f"{r.rfe} ({r.inertia})" for r in rows)]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

        def row(label, values):
            lines.append("| " + " | ".join([label, *values]) + " |")

        row("coordinates n (free)", [f"{r.coordinates} ({r.free})" for r in rows])
        row(
            "mass matrix M (M_ff)",
            [f"{r.mass_matrix[0]}×{r.mass_matrix[1]} ({r.free_mass_matrix[0]}×{r.free_mass_matrix[1]})" for r in rows],
        )
        for i in range(3):
            row(
                f"f{i + 1} Hz (E-B {self.euler_bernoulli_hz[i]:.3f})",
                [f"{r.frequencies_hz[i]:.3f} ({r.eb_error[i]:+.2%})" for r in rows],
            )
        row("simulate() s", [f"{r.simulate_s:.3f}" for r in rows])
        row("build+simulate+metric s", [f"{r.wall_time_s:.3f}" for r in rows])
        row("method", [r.method + (f" (fallback: {r.fallback})" if r.fallback else "") for r in rows])
        row("residual tip range mm", [f"{r.residual_tip_range_mm:.5f}" for r in rows])
        row("residual joint range mrad", [f"{r.residual_joint_range_mrad:.5f}" for r in rows])
        return "\n".join(lines)


def _variant(braking_time, damping, repeat, **kw) -> tuple[VariantResult, Scenario]:
    def build():
        return planar(braking_time, damping, **kw)

    scenario = build()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = scenario.simulate()  # warm-up: one-time compilation excluded from the timings
    builds, sims, walls = [], [], []
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        sc = build()
        t1 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FallbackWarning)  # the result records the fallback
            result = sc.simulate()
        t2 = time.perf_counter()
        vib = sc.residual(result)
        t3 = time.perf_counter()
        builds.append(t1 - t0)
        sims.append(t2 - t1)
        walls.append(t3 - t0)
    eb = euler_bernoulli_frequencies(3)
    freqs, share = inplane_bending_frequencies(scenario, 3)
    first = {}
    for f, group, _ in mode_groups(scenario):
        first.setdefault(group, f)
    n, nf = scenario.model.n, result.free.size
    inertia = kw.get("inertia") or ("solid" if kw.get("rfe") == "classical" else "printed")
    return VariantResult(
        rfe=kw.get("rfe", "modified"),
        inertia=inertia,
        coordinates=n,
        free=nf,
        mass_matrix=(n, n),
        free_mass_matrix=(nf, nf),
        frequencies_hz=freqs,
        bending_share=share,
        eb_error=freqs / eb - 1.0,
        first_other_hz=first,
        build_s=min(builds),
        simulate_s=min(sims),
        wall_time_s=min(walls),
        method=result.method,
        fallback=result.fallback or (str(caught[0].message) if caught else None),
        residual_tip_range_mm=1e3 * vib.tip_range,
        residual_joint_range_mrad=1e3 * vib.joint_range[sc.residual_joints[0]],
    ), scenario


def classical_vs_modified(
    sections: int = 10, braking_time: float = 0.509, damping: float = 1.0, *, repeat: int = 3
) -> ComparisonResult:
    """The planar scenario with modified and with classical RFE.

    Modified: ``planar(braking_time, damping)`` — the printed element data for 10
    sections, else the beam from physics (thin-rod inertia). Classical:
    ``planar(..., rfe="classical")`` — the same beam from physics (EI = 1586.5 N·m²,
    ρA = 3.15 kg/m, d = 0.02 m, G = E/2.6, κ = 0.886, solid inertia), six joints per SDE.
    A third case, modified with solid inertia, shows how much of the difference the solid
    elements' extra rotary inertia m·r²/4 makes rather than the extra DOFs.

    Args:
      sections: SDEs of the beam.  braking_time: Δt_b, s.  damping: c of a 0.1 m SDE.
      repeat: timed runs per variant (the best is reported), after one warm-up run.
    """
    extra = {} if sections == PLANAR_BEAM["sections"] else {"sections": sections}
    modified, _ = _variant(braking_time, damping, repeat, **extra)
    reference, _ = _variant(braking_time, damping, repeat, inertia="solid", sections=sections)
    classical, _ = _variant(braking_time, damping, repeat, rfe="classical", sections=sections)
    diff = classical.residual_tip_range_mm - modified.residual_tip_range_mm
    return ComparisonResult(
        modified=modified,
        classical=classical,
        reference=reference,
        euler_bernoulli_hz=euler_bernoulli_frequencies(3),
        braking_time=float(braking_time),
        damping=float(damping),
        residual_difference_mm=diff,
        residual_difference_rel=diff / modified.residual_tip_range_mm,
        frequency_difference_rel=classical.frequencies_hz / modified.frequencies_hz - 1.0,
        time_ratio=classical.simulate_s / modified.simulate_s,
    )


@dataclass(frozen=True)
class DiscretisationCase:
    """One section count of :func:`discretisation_study`.

    Attributes:
      sections: m.  sde_damping: c per SDE, N·m·s/rad (= damping·m/10).
      frequencies_hz: (3,) first bending frequencies (final pose).  period_s: T₁.
      residual_tip_range_mm: at the fixed braking length.
      estimate_s: n·T₁ nearest the fixed braking length.
      optimal_braking_s: the residual's local minimum nearest the estimate.
      optimal_residual_mm: the residual there.  method: "optimize"
        (:func:`rfemb.analysis.optimize_braking`) or "sweep" (two batched sweeps, see
        :func:`discretisation_study`).  resolution_s: s, tolerance (optimize) or grid
        spacing (sweep) in Δt_b.  n_simulations: cases run, the fixed-Δt_b one included.
      sweep_fallbacks: sweep cases that left the batched modal path (0 expected).
    """

    sections: int
    sde_damping: float
    frequencies_hz: np.ndarray
    period_s: float
    residual_tip_range_mm: float
    estimate_s: float
    optimal_braking_s: float
    optimal_residual_mm: float
    method: str
    resolution_s: float
    n_simulations: int
    sweep_fallbacks: int = 0


def discretisation_study(
    sections=(10, 20, 40),
    braking_time: float = 0.509,
    damping: float = 1.0,
    *,
    optimizer: str = "auto",
    coarse: int = 61,
    fine: int = 41,
) -> list[DiscretisationCase]:
    """Residual at a fixed Δt_b and the best Δt_b near it for the modified planar beam from
    physics (EI = 1586.5 N·m², ρA = 3.15 kg/m) cut into each number of `sections`.

    The SDE damping keeps the paper's loss time c/k: c_SDE = damping·sections/10 (see
    :func:`rfemb.paper._scenarios.planar`). The best braking length is the local minimum of the
    residual tip range nearest the first-mode multiple n·T₁ closest to `braking_time`:

    * ``optimizer="optimize"``: :func:`rfemb.analysis.optimize_braking` (near =
      `braking_time`; a batched sweep over n·T₁ ± T₁/2, then bounded Brent to 1e-5 s);
    * ``optimizer="sweep"``: two batched sweeps (:func:`rfemb.analysis.braking_sweep`),
      `coarse` points over n·T₁ ± T₁/4, then `fine` points over ±1 coarse step around its
      argmin (resolution ~0.03 ms with the defaults);
    * ``"auto"`` (default): "optimize".

    (Measured at 10, 20, 40 sections: both agree to 0.02 ms in Δt_b and 0.05 % in the
    residual there.)
    """
    if optimizer not in ("auto", "optimize", "sweep"):
        raise ModelError(f"`optimizer` must be 'auto', 'optimize' or 'sweep', got {optimizer!r}")
    out = []
    for m in sections:
        scenario = planar(braking_time, damping, sections=int(m))
        common = _fixed_length(scenario, int(m), braking_time)
        if optimizer == "sweep":
            out.append(_best_by_sweeps(scenario, common, coarse, fine))
        else:
            out.append(_best_by_optimizer(scenario, common, braking_time))
    return out


def _fixed_length(scenario: Scenario, sections: int, braking_time: float) -> dict:
    """The :class:`DiscretisationCase` fields of `scenario` (a beam of `sections` sections) at
    its own braking length, `braking_time` s."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FallbackWarning)  # the result records the fallback
        result = scenario.simulate()
    vib = scenario.residual(result)
    K, M, _, _ = _linear_problem(scenario)
    freqs = np.sqrt(np.clip(eigh(K, M, eigvals_only=True)[:3], 0.0, None)) / (2.0 * math.pi)
    period = 1.0 / freqs[0]
    estimate = max(1, round(braking_time / period)) * period
    return dict(
        sections=sections,
        sde_damping=float(scenario.model.damping[scenario.residual_joints[0]]),
        frequencies_hz=freqs,
        period_s=float(period),
        residual_tip_range_mm=1e3 * vib.tip_range,
        estimate_s=float(estimate),
    )


def _best_by_optimizer(scenario: Scenario, common: dict, braking_time: float) -> DiscretisationCase:
    """The best length by :func:`rfemb.analysis.optimize_braking` near `braking_time`."""
    opt = optimize_braking(scenario, near=float(braking_time))
    return DiscretisationCase(
        **common,
        optimal_braking_s=float(opt.braking_time),
        optimal_residual_mm=1e3 * float(opt.tip_range),
        method="optimize",
        resolution_s=1e-5,
        n_simulations=int(opt.n_simulations) + 1,
    )


def _best_by_sweeps(scenario: Scenario, common: dict, coarse: int, fine: int) -> DiscretisationCase:
    """The best length by two batched sweeps: `coarse` points over n·T₁ ± T₁/4, then `fine`
    points over ±1 coarse step around its argmin."""
    estimate, half = common["estimate_s"], 0.25 * common["period_s"]
    grid = np.linspace(estimate - half, estimate + half, coarse)
    first = braking_sweep(scenario, grid)
    best = grid[np.nanargmin(first.tip_range)]
    step = grid[1] - grid[0]
    fine_grid = np.linspace(best - step, best + step, fine)
    second = braking_sweep(scenario, fine_grid)
    i = int(np.nanargmin(second.tip_range))
    return DiscretisationCase(
        **common,
        optimal_braking_s=float(fine_grid[i]),
        optimal_residual_mm=1e3 * float(second.tip_range[i]),
        method="sweep",
        resolution_s=float(fine_grid[1] - fine_grid[0]),
        n_simulations=coarse + fine + 1,
        sweep_fallbacks=sum(f is not None for f in first.fallbacks + second.fallbacks),
    )


def discretisation_table(cases: list[DiscretisationCase], braking_time: float = 0.509) -> str:
    """Markdown table of :func:`discretisation_study`."""
    lines = [
        f"| sections | c per SDE | f1, f2, f3 Hz | residual at {braking_time} s mm | n·T₁ s | "
        "best Δt_b s | residual there mm |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in cases:
        lines.append(
            f"| {c.sections} | {c.sde_damping:g} | {', '.join(f'{f:.3f}' for f in c.frequencies_hz)} | "
            f"{c.residual_tip_range_mm:.4f} | {c.estimate_s:.4f} | {c.optimal_braking_s:.5f} | "
            f"{c.optimal_residual_mm:.5f} |"
        )
    return "\n".join(lines)
