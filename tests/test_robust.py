"""Robust braking over a stiffness/damping band (rfemb.analysis._robust) and the stiffness study
(rfemb.paper._stiffness_study).

Independent checks rebuild every uncertain beam by hand (`Model.with_spring_dampers` on the
SDE joints) and simulate it on its own (`Scenario.simulate` + `Scenario.residual`), where
the library uses batched sweeps. Both run the same integrator and locate the window's
extrema exactly, but the batched sweep cuts phase A at every case's braking start, so its
steps differ: they agree to 1e-6 relative or 1 nm (a residual near its minimum, 0.25 mm,
differs by 3.5e-10 m).

The robust optimum is checked by brute force on a ±5 % band (its whole search interval on a
1 ms grid, a 0.2 ms grid around it with a 4x denser stiffness band) and its mean against an
8x denser band.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import rfemb
from conftest import assert_one_line_error
from rfemb._validate import finite_number, finite_values
from rfemb.analysis import optimize_braking, perturbed_scenario, robust_braking
from rfemb.analysis._robust import PHASE_STEP, stiffness_samples, two_stage_residual
from rfemb.paper import planar, stiffness_study

SAME, NM = 1e-6, 1e-9
"""Batched sweep vs a single simulation of the same case: relative, and absolute (m)."""


def by_hand(scenario, scale: float, damping: float | None = None):
    """`scenario` with the SDE stiffness × scale (and damping c), built without rfemb.analysis._robust."""
    model = scenario.model
    sde = model.stiffness > 0
    stiffness = np.where(sde, model.stiffness * scale, 0.0)
    new = model.with_spring_dampers(
        stiffness=stiffness, damping=None if damping is None else np.where(sde, damping, model.damping)
    )
    return dataclasses.replace(scenario, model=new)


def residual(scenario, braking: float) -> float:
    """Residual tip range (m) of one simulation."""
    case = scenario.with_braking(braking)
    return case.residual(case.simulate()).tip_range


@pytest.fixture(scope="module")
def nominal():
    return optimize_braking(planar(damping=1.0))


@pytest.fixture(scope="module")
def band(nominal):
    """Planar, c = 1, stiffness ±10 %, searched one period around the nominal optimum."""
    return robust_braking(planar(damping=1.0), 10.0, nominal=nominal)


@pytest.mark.slow
def test_robust_worst_case_not_above_nominal(band, nominal):
    assert band.nominal_braking_time == nominal.braking_time
    assert band.bounds[0] <= band.braking_time <= band.bounds[1] and not band.at_bound
    assert band.worst_residual <= band.nominal_worst_residual  # the nominal length is a candidate
    assert band.improvement >= 1.0
    assert band.worst_residual == band.residuals.max() and band.nominal_worst_residual == band.nominal_residuals.max()
    # ±10 % stiffness moves the 6·T₁ minimum by ±0.15·T₁: the nominal optimum loses most of its gain
    assert band.degradation > 5.0


def worst_cases(scenario, scales, times) -> np.ndarray:
    """(S, N) residual tip ranges (m) of the by-hand beams `scales` at braking lengths `times`,
    one batched sweep per beam."""
    return np.array([rfemb.analysis.braking_sweep(by_hand(scenario, s), times).tip_range for s in scales])


def test_robust_residuals_and_mean_recomputed(band):
    """Every sampled residual and the band's mean, recomputed from single simulations."""
    s = band.stiffness_scales
    assert s[0] == pytest.approx(0.9) and s[-1] == pytest.approx(1.1) and 1.0 in s and s.size % 2 == 1
    for braking, reported, mean in (
        (band.braking_time, band.residuals, band.mean_residual),
        (band.nominal_braking_time, band.nominal_residuals, band.nominal_mean_residual),
    ):
        sc = planar(damping=1.0)
        values = np.array([residual(by_hand(sc, scale), braking) for scale in s])
        np.testing.assert_allclose(reported[:, 0], values, rtol=SAME, atol=NM)
        uniform_mean = np.trapezoid(values, s) / (s[-1] - s[0])  # mean over s uniform on the band
        assert mean == pytest.approx(uniform_mean, rel=SAME, abs=NM)


DENSER = 8
"""The dense band's intervals per interval of the sampled one."""


@pytest.fixture(scope="module")
def dense_band(band):
    """(scales (8·(S-1) + 1,), residuals (2, ·) m at the robust and the nominal length): an
    8x denser stiffness band, the samples among it."""
    scales = np.linspace(0.9, 1.1, DENSER * (band.stiffness_scales.size - 1) + 1)
    values = worst_cases(planar(damping=1.0), scales, [band.braking_time, band.nominal_braking_time]).T
    return scales, values


def test_robust_worst_case_not_missed_between_samples(band, dense_band):
    """The denser band finds no worse case at either length than the samples (the phase moves
    ≤ 1/8 period between samples: a missed peak is ≤ 1 - cos(π/16) ≈ 2 %)."""
    _, values = dense_band
    np.testing.assert_allclose(
        values[:, ::DENSER], [band.residuals[:, 0], band.nominal_residuals[:, 0]], rtol=SAME, atol=NM
    )  # the samples themselves
    for dense, worst in zip(values, (band.worst_residual, band.nominal_worst_residual)):
        assert worst * (1 - SAME) - NM <= dense.max() <= worst * 1.02


def trapezoid_error_bound(amplitude: float, intervals: int, step: float) -> float:
    """m, bound on the trapezoidal mean's error over a band of N = `intervals` equal intervals
    of `step` = Δθ rad of phase each, for a residual A·|sin θ| (+ smooth parts) with at most
    one notch (kink) in the band: the curvature's share A·Δθ²/12 (|f''| ≤ A), plus the notch's
    interval, which the trapezoid overestimates by at most A·Δθ²/4, spread over the band's
    N·Δθ: A·Δθ/(4N)."""
    return amplitude * (step**2 / 12 + step / (4 * intervals))


def test_robust_mean_against_a_denser_band(band, dense_band):
    """The reported means (7 samples) against the trapezoidal mean of 49: within the sum of the
    two rules' error bounds, with the samples' phase step Δθ ≤ π/8 (PHASE_STEP periods), the
    dense band's 1/8 of it, and A ≤ the band's worst case: 3.0 % of the worst case (the
    measured difference: 1.8 % of the dense mean, 1.0 % of the worst case)."""
    scales, values = dense_band
    intervals, step = band.stiffness_scales.size - 1, np.pi * PHASE_STEP
    for dense, mean, worst in zip(
        values, (band.mean_residual, band.nominal_mean_residual), (band.worst_residual, band.nominal_worst_residual)
    ):
        dense_mean = np.trapezoid(dense, scales) / (scales[-1] - scales[0])
        bound = trapezoid_error_bound(worst, intervals, step) + trapezoid_error_bound(
            worst, DENSER * intervals, step / DENSER
        )
        assert abs(mean - dense_mean) <= bound


@pytest.fixture(scope="module")
def small_band(nominal):
    """Planar, c = 1, stiffness ±5 % (5 samples), searched one period around the nominal optimum."""
    return robust_braking(planar(damping=1.0), 5.0, nominal=nominal)


@pytest.mark.slow
def test_no_braking_length_beats_the_robust_one(small_band):
    """Brute force: on a 1 ms grid over the whole search interval, the band's samples find no
    length with a lower worst case; on a 0.2 ms grid within ±5 ms of the result, nor does a
    4x denser band (which holds the samples, so its worst case is never below theirs: no
    sampling tolerance is needed). The search brackets the minimiser to xtol (1e-4 s), so the
    reported value may exceed the least by the worst case's slope × xtol (slope measured on the
    0.2 ms grid); the grids' points hold no value below that."""
    r, sc = small_band, planar(damping=1.0)
    lo, hi = r.bounds
    coarse = worst_cases(sc, r.stiffness_scales, np.arange(lo, hi + 1e-9, 1e-3)).max(axis=0)
    near = np.clip(r.braking_time + 2e-4 * np.arange(-25, 26), lo, hi)
    dense_scales = np.linspace(0.95, 1.05, 4 * (r.stiffness_scales.size - 1) + 1)
    fine = worst_cases(sc, dense_scales, np.unique(near))
    slope = np.abs(np.diff(fine[::4].max(axis=0))).max() / 2e-4  # m/s, of the samples' worst case
    tolerance = slope * r.xtol + NM
    assert coarse.min() >= r.worst_residual - tolerance
    assert fine.max(axis=0).min() >= r.worst_residual - tolerance
    # the least worst case sits in the narrow basin next to the nominal optimum, not at the
    # interval's end (where a search around the best grid point alone would stop: 2.70 mm)
    assert not r.at_bound and abs(r.braking_time - r.nominal_braking_time) < 2e-3
    assert r.worst_residual < 0.97 * r.nominal_worst_residual


def test_stiffness_samples_resolve_the_phase():
    s = stiffness_samples(0.1, 25.0)
    phase = 25.0 * np.sqrt(s)  # periods of braking on each sampled beam (T₁ ∝ 1/√s)
    assert np.diff(phase).max() <= PHASE_STEP
    assert s[0] == pytest.approx(0.9) and s[-1] == pytest.approx(1.1) and s.size % 2 == 1
    assert stiffness_samples(1e-6, 7.0).size == 5


def test_small_band_recovers_the_nominal_optimum(nominal):
    tiny = robust_braking(planar(damping=1.0), 1e-4, nominal=nominal)
    assert abs(tiny.braking_time - nominal.braking_time) <= 2e-4
    # the nominal beam is a sample, so no length does better than its own optimum
    assert nominal.tip_range * (1 - 1e-6) <= tiny.worst_residual <= tiny.nominal_worst_residual
    assert tiny.nominal_worst_residual == pytest.approx(nominal.tip_range, rel=1e-4)


@pytest.mark.slow
def test_damping_range(nominal):
    """c ∈ [0.5, 5] as well, searched in a narrow range: 3 damping samples, worst case at a
    sample, and no worse damping between the samples."""
    sc = planar(damping=1.0)
    r = robust_braking(sc, 2.0, damping_range=(0.5, 5.0), bounds=(0.47, 0.485), nominal=nominal)
    np.testing.assert_allclose(r.dampings, [0.5, 2.75, 5.0])
    assert r.residuals.shape == (r.stiffness_scales.size, 3) and r.damping_range == (0.5, 5.0)
    assert r.worst_residual <= r.nominal_worst_residual
    scale, damping = r.worst_case
    assert r.residuals[list(r.stiffness_scales).index(scale), list(r.dampings).index(damping)] == r.worst_residual
    dense = [residual(by_hand(sc, scale, c), r.braking_time) for c in np.linspace(0.5, 5.0, 7)]
    assert max(dense) <= r.worst_residual * 1.02


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"stiffness_pct": 0.0}, "stiffness_pct"),
        ({"stiffness_pct": 50.0}, "stiffness_pct"),
        ({"stiffness_pct": float("nan")}, "stiffness_pct"),
        ({"stiffness_pct": "10"}, "stiffness_pct"),
        ({"stiffness_pct": True}, "stiffness_pct"),
        ({"damping_range": (2.0, 1.0)}, "damping_range"),
        ({"damping_range": (-1.0, 1.0)}, "damping_range"),
        ({"damping_range": (1.0,)}, "damping_range"),
        ({"damping_range": (0.0, float("inf"))}, "damping_range"),
        ({"damping_range": 5.0}, "damping_range"),
        ({"damping_range": "ab"}, "damping_range"),
        ({"damping_samples": 1}, "damping_samples"),
        ({"xtol": 0.0}, "xtol"),
    ],
)
def test_robust_input_errors(kwargs, fragment):
    args = {"stiffness_pct": 10.0} | kwargs
    with pytest.raises(rfemb.ModelError, match=fragment):
        robust_braking(planar(), args.pop("stiffness_pct"), **args)


def test_finite_number_and_values_checks():
    """The one number check (rfemb._validate) as the analyses use it."""
    assert finite_number("x", np.float32(2.5)) == 2.5 and type(finite_number("x", 3)) is float
    for bad in (True, "1", None, float("nan"), float("inf"), [1.0]):
        with pytest.raises(rfemb.ModelError, match=r"`x` must be a finite number, got"):
            finite_number("x", bad)
    with pytest.raises(rfemb.ModelError, match=r"^`x` must be > 1, got 1$"):
        finite_number("x", 1, "> 1", lambda v: v > 1)
    np.testing.assert_array_equal(finite_values("v", 2.0, "> 0", lambda v: (v > 0).all()), [2.0])
    for bad in ([], [[1.0]], [1.0, float("nan")], "ab", [0.0]):
        with pytest.raises(rfemb.ModelError, match="`v` must be a non-empty 1-D sequence of finite values > 0"):
            finite_values("v", bad, "> 0", lambda v: (v > 0).all())


def test_robust_bounds_must_hold_the_given_nominal(nominal):
    with pytest.raises(rfemb.ModelError, match="hold the nominal optimum"):
        robust_braking(planar(damping=1.0), 10.0, nominal=nominal, bounds=(0.5, 0.6))


def test_perturbed_scenario_errors_and_result():
    sc = planar(damping=1.0)
    with pytest.raises(rfemb.ModelError, match="stiffness_scale"):
        perturbed_scenario(sc, 0.0)
    rigid = dataclasses.replace(sc, model=sc.model.with_spring_dampers(stiffness=np.zeros(sc.model.n)))
    with pytest.raises(rfemb.ModelError, match="no spring-damper joint"):
        perturbed_scenario(rigid, 1.1)
    soft = perturbed_scenario(sc, 0.5, 2.0)
    np.testing.assert_array_equal(soft.model.stiffness[3:], 0.5 * 1.5865e4)
    np.testing.assert_array_equal(soft.model.damping[3:], 2.0)
    np.testing.assert_array_equal(soft.model.stiffness[:3], 0.0)
    assert soft.damping == 2.0 and sc.model.stiffness[3] == 1.5865e4  # the original is untouched


def test_two_stage_residual_on_a_soft_beam():
    """0.1× stiffness (the modal integrator refuses its deflections): the two-stage route
    equals "modal-radau" on the whole motion (2 ms steps, extrema sampled every 1e-4 s) to
    2e-5: the exact linear tail vs the nonlinear solution after the stop, at ~4 mm residual."""
    case = by_hand(planar(damping=1.0), 0.1).with_braking(1.0)
    full = case.simulate(method="modal-radau")
    reference = case.residual(full).tip_range
    assert two_stage_residual(case) == pytest.approx(reference, rel=2e-5)


@pytest.fixture(scope="module")
def tiny_study():
    """2 stiffnesses × 1 damping, braking up to 0.5 s."""
    return stiffness_study((1.0, 2.0), (1.0,), longest=0.5)


@pytest.mark.slow
def test_stiffness_study_columns_consistent(tiny_study):
    assert [c.stiffness_scale for c in tiny_study.cases] == [1.0, 2.0] and tiny_study.longest == 0.5
    for case in tiny_study.cases:
        assert case.sde_damping == pytest.approx(np.sqrt(case.stiffness_scale))
        assert case.damping_ratio == pytest.approx(0.0024925, rel=1e-3)  # c·√s keeps ζ₁ (c = 1: 0.0024925)
        assert case.period == pytest.approx(0.0794448 / np.sqrt(case.stiffness_scale), rel=1e-3)
        for pick in (case.lowest, case.tuned):
            assert pick.mode_multiple == pytest.approx(pick.braking_time / case.period)
            b, half, baseline = pick.braking_time, 0.5 * case.period, pick.baseline_braking_time
            if b + half <= tiny_study.longest:  # the half period after b, else the one before
                assert b <= baseline <= b + half
            else:
                assert b - half <= baseline <= b
            assert pick.reduction_factor == pick.baseline_residual / pick.residual >= 1.0
            assert pick.sensitivity == max(pick.softer_residual, pick.stiffer_residual) / pick.residual
            assert pick.kept_reduction_factor == pytest.approx(pick.reduction_factor / pick.sensitivity)
        assert case.lowest.residual <= case.tuned.residual
        assert case.tuned.reduction_factor >= case.lowest.reduction_factor / 1.08  # picked with grid baselines
        assert 0.5 * case.period <= case.lowest.braking_time <= 0.5
    assert tiny_study.n_simulations == sum(c.n_simulations for c in tiny_study.cases)


def test_stiffness_study_values_recomputed(tiny_study):
    """The s = 2 beam by hand: its residual at both picks, the lowest one below a sweep of the
    whole range, and the ±5 % beams' residuals at the lowest-residual length."""
    case = tiny_study.cases[1]
    beam = by_hand(planar(damping=np.sqrt(2.0)), 2.0)
    for pick in (case.lowest, case.tuned):
        assert residual(beam, pick.braking_time) == pytest.approx(pick.residual, rel=SAME, abs=NM)
    sweep = rfemb.analysis.braking_sweep(beam, np.linspace(0.1, 0.5, 41))
    assert case.lowest.residual <= sweep.tip_range.min()
    for scale, reported in ((0.95, case.lowest.softer_residual), (1.05, case.lowest.stiffer_residual)):
        assert residual(by_hand(beam, scale), case.lowest.braking_time) == pytest.approx(reported, rel=SAME, abs=NM)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"scales": ()}, "scales"),
        ({"scales": (0.0,)}, "scales"),
        ({"scales": (float("nan"),)}, "scales"),
        ({"scales": "soft"}, "scales"),
        ({"dampings": (-1.0,)}, "dampings"),
        ({"error_pct": 0.0}, "error_pct"),
        ({"longest": 2.5}, "longest"),
        ({"xtol": -1.0}, "xtol"),
        ({"scales": (1.0, 0.1), "longest": 0.05}, r"must exceed T₁/2, .*: T₁/2 = 0\.1256 s at s = 0\.1$"),
        (
            {"scales": (1.0, 2.0), "dampings": (1.0, 5.0), "longest": 0.02},
            r"T₁/2 = 0\.03972 s at s = 1, T₁/2 = 0\.02809 s at s = 2$",
        ),
    ],
)
def test_stiffness_study_input_errors(kwargs, fragment):
    with pytest.raises(rfemb.ModelError, match=fragment):
        stiffness_study(**({"scales": (1.0,), "dampings": (1.0,)} | kwargs))


# -- command line ---------------------------------------------------------------------------


@pytest.mark.slow
def test_optimize_robust_json(capsys):
    from rfemb.cli import main

    assert (
        main(["optimize", "planar", "--range", "0.47", "0.485", "--robust", "2", "--damping-range", "1", "2", "--json"])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    for key in (
        "braking_time",
        "residual_tip_range_mm",
        "estimate_s",
        "baseline_braking_time",
        "baseline_residual_tip_range_mm",
        "reduction_factor",
        "n_simulations",
        "wall_time_s",
    ):
        assert key in out  # DESIGN §4 keys unchanged
    robust = out["robust"]
    assert set(robust) == {
        "stiffness_pct",
        "damping_range",
        "stiffness_scales",
        "dampings",
        "bounds_s",
        "at_bound",
        "braking_time",
        "worst_residual_tip_range_mm",
        "mean_residual_tip_range_mm",
        "worst_case",
        "nominal_braking_time",
        "nominal_residual_tip_range_mm",
        "nominal_worst_residual_tip_range_mm",
        "nominal_mean_residual_tip_range_mm",
        "degradation_factor",
        "improvement_factor",
        "n_simulations",
        "wall_time_s",
    }
    assert robust["stiffness_pct"] == 2.0 and robust["damping_range"] == [1.0, 2.0]
    assert robust["bounds_s"] == [0.47, 0.485]
    assert robust["nominal_braking_time"] == out["braking_time"]
    assert robust["nominal_residual_tip_range_mm"] == pytest.approx(out["residual_tip_range_mm"])
    assert robust["worst_residual_tip_range_mm"] <= robust["nominal_worst_residual_tip_range_mm"]
    assert robust["mean_residual_tip_range_mm"] <= robust["worst_residual_tip_range_mm"]
    assert robust["worst_case"]["damping"] in robust["dampings"]


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["optimize", "planar", "--damping-range", "1", "2"], "--damping-range needs --robust"),
        (["optimize", "planar", "--robust", "0"], "--robust must be"),
        (["optimize", "planar", "--robust", "50"], "--robust must be"),
        (["optimize", "planar", "--robust", "ten"], "--robust"),
        (["optimize", "planar", "--robust", "10", "--damping-range", "2", "1"], "--damping-range A B"),
        (["optimize", "planar", "--robust", "10", "--damping-range", "-1", "1"], "--damping-range A B"),
        (["optimize", "planar", "--robust", "10", "--objective", "joint:4"], "--objective"),
        (["optimize", "planar", "--robust", "10", "--max-decel", "5"], "--max-decel"),
        (["stiffness-study", "--scales", "1", "0"], "--scales must all be > 0"),
        (["stiffness-study", "--dampings", "-1"], "--dampings must all be ≥ 0"),
        (["stiffness-study", "--error", "60"], "--error must be"),
        (["stiffness-study", "--longest", "3"], "--longest must be"),
        (
            ["stiffness-study", "--scales", "1", "--dampings", "1", "--longest", "0.02"],
            "`longest` (0.02 s) must exceed T₁/2, the shortest braking searched, of every beam; it does not: "
            "T₁/2 = 0.03972 s at s = 1",
        ),
        (["stiffness-study", "--dampings", "x"], "--dampings"),
    ],
)
def test_bad_input_is_one_line_exit_2(argv, fragment, capsys):
    assert_one_line_error(argv, fragment, capsys)


def test_stiffness_study_out_must_be_a_directory(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("")
    assert_one_line_error(["stiffness-study", "--scales", "1", "--out", str(target)], "not a directory", capsys)


@pytest.mark.slow
def test_stiffness_study_cli_files(tmp_path, capsys):
    from rfemb.cli import main

    assert (
        main(
            [
                "stiffness-study",
                "--scales",
                "1",
                "--dampings",
                "1",
                "--longest",
                "0.3",
                "--out",
                str(tmp_path / "out"),
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["n_cases"] == 1 and len(out["cases"]) == 1 and out["longest_s"] == 0.3
    lines = (tmp_path / "out" / "stiffness_study.csv").read_text().splitlines()
    header = [line for line in lines if not line.startswith("#")]
    assert header[0].split(",") == list(out["cases"][0]) and len(header) == 2
    values = dict(zip(header[0].split(","), header[1].split(",")))
    assert float(values["tuned_reduction_factor"]) == pytest.approx(out["cases"][0]["tuned_reduction_factor"], rel=1e-9)
    assert (tmp_path / "out" / "stiffness_study.png").stat().st_size > 10_000


@pytest.mark.slow
def test_optimize_robust_text(capsys):
    from rfemb.cli import main

    assert main(["optimize", "planar", "--range", "0.47", "0.485", "--robust", "2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].startswith("optimum   Δt_b = ")  # the nominal lines first, unchanged
    robust = next(line for line in lines if line.startswith("robust    stiffness ±2 % (5 × 1 models"))
    assert "searched [0.4700, 0.4850] s" in robust and "worst" in robust and "mean" in robust
    assert any(line.startswith("nominal optimum in the band: worst") for line in lines)
    assert lines[-1].startswith("robust search: ")
