"""Stop shapes (`rfemb.analysis._shaping`) and `rfemb compare-stops`.

* The ZV and ZVD impulse sequences: amplitudes summing to 1, and the damped mode they are
  designed for left exactly still (the residual-vibration sum, analytic, ~1e-16); the
  shaped stops built from them leave a damped linear oscillator still (its response to
  the drive's own piecewise-constant q'', in closed form) to 1e-12 of the constant stop's.
* Every shape: unit area, mean time, q'' continuous for the S-curve; on the planar
  scenario, against the paper's braking of the same duration T: the same phase-A speeds and
  final pose (to 1e-14 rad), the braking start T/2 - τ̄ later and the distance covered
  during the stop w·(τ̄ - T/2) different (analytic: 0 for the symmetric shapes, -w·h(1-K)/
  (2(1+K)) for ZV, twice that for ZVD); the constant shape is the scenario's own Braking.
* Peak decelerations per joint type (rad/s² and m/s² apart, the gantry's track and yaw).
* The comparison on a short grid: its shapes, the paper's optimum as reference, the
  robustness ordering; the CLI's files, JSON, --set and one-line errors.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math

import numpy as np
import pytest

from conftest import assert_one_line_error
from rfemb._errors import ModelError
from rfemb.analysis import _shaping as shaping
from rfemb.analysis import perturbed_scenario
from rfemb.analysis._shaping import Mode
from rfemb.cli import main
from rfemb.io import load_scenario
from rfemb.model import Locked
from rfemb.paper import planar

MODES = [Mode(2 * math.pi * 12.6, 0.0025), Mode(40.0, 0.0), Mode(300.0, 0.3)]
SHAPED = ("zv", "zvd")


@pytest.fixture(scope="module")
def scenario():
    return planar()


@pytest.fixture(scope="module")
def mode(scenario):
    return shaping.first_mode(scenario)


def pole_sum(amplitudes, times, mode: Mode, power: int = 0) -> complex:
    """Σ A_i t_i^power e^{(σ + iω_d) t_i}: the residual vibration of the mode after impulses
    A_i at t_i is |power = 0 sum|·e^{-σ t_n} (Singer & Seering); power = 1 is its ω-derivative
    up to a factor."""
    sigma = mode.zeta * mode.omega
    omega_d = mode.omega * math.sqrt(1.0 - mode.zeta**2)
    return complex(np.sum(amplitudes * times**power * np.exp((sigma + 1j * omega_d) * times)))


@pytest.mark.parametrize("m", MODES, ids=["planar-like", "undamped", "zeta-0.3"])
@pytest.mark.parametrize("kind", SHAPED)
def test_impulse_sequences_cancel_their_mode(kind, m):
    amplitudes, times = shaping.impulses(kind, m)
    assert amplitudes.sum() == pytest.approx(1.0, abs=1e-15) and (amplitudes > 0).all()
    assert times[0] == 0.0 and np.allclose(np.diff(times), m.damped_half_period, rtol=1e-15)
    scale = np.sum(amplitudes * np.exp(m.zeta * m.omega * times))  # the sum's terms' size
    assert abs(pole_sum(amplitudes, times, m)) <= 1e-15 * scale  # round-off of a few terms
    if kind == "zvd":  # zero derivative in ω too: the robust one
        assert abs(pole_sum(amplitudes, times, m, power=1)) <= 1e-15 * scale * times[-1]
    else:
        assert abs(pole_sum(amplitudes, times, m, power=1)) > 0.1 * scale * times[-1]


def acceleration_steps(drive) -> tuple[np.ndarray, np.ndarray]:
    """(times, jumps of q'') of a drive whose q'' is constant between breakpoints."""
    times = np.array(drive.breakpoints)
    jumps = np.array([drive(t)[2] - drive(t, t - 1e-9)[2] for t in times])
    return times, jumps


def oscillator_residual(drive, m: Mode) -> float:
    """Amplitude of the free vibration left in x'' + 2ζω x' + ω² x = q''(t) once q'' is back
    to 0, for a drive with piecewise-constant q'' (closed form: the step responses of its
    jumps; the constant parts cancel since the jumps sum to 0), × ω²·e^{σ t_end}."""
    times, jumps = acceleration_steps(drive)
    assert abs(jumps.sum()) <= 1e-12 * np.abs(jumps).max()
    return abs(pole_sum(jumps, times, m))


@pytest.mark.parametrize("kind", SHAPED)
@pytest.mark.parametrize("duration", [0.1, 0.3, 0.77])
def test_shaped_stops_leave_a_damped_oscillator_still(kind, duration):
    m = MODES[0]
    deceleration = shaping.shape(kind, duration, mode=m)
    shaped = shaping.stop_drive(deceleration, 1.3, 0.2, start=0.4)
    t_b = duration - shaping.impulses(kind, m)[1][-1]
    unshaped = shaping.stop_drive(shaping.shape("constant", t_b), 1.3, 0.2, start=0.4)
    for drive in (shaped, unshaped):  # q'' really is piecewise constant: q quadratic on every piece
        assert np.all(drive.ppoly.c[:-3] == 0.0)
    assert oscillator_residual(unshaped, m) > 1e-2 * 1.3 / t_b  # the plain stop does excite it
    assert oscillator_residual(shaped, m) <= 1e-12 * oscillator_residual(unshaped, m)


@pytest.mark.parametrize("profile", shaping.PROFILES)
@pytest.mark.parametrize("duration", [0.2, 0.5])
def test_shapes_have_unit_area_and_their_mean_time(profile, duration):
    m = MODES[0]
    a = shaping.shape(profile, duration, mode=m)
    assert a.x[0] == 0.0 and a.x[-1] == pytest.approx(duration, rel=1e-15)
    assert float(a.antiderivative()(duration)) == pytest.approx(1.0, abs=1e-14)
    assert (a(np.linspace(0.0, duration, 1001)) >= 0.0).all()
    expected = duration / 2  # symmetric shapes
    if profile in SHAPED:
        amplitudes, times = shaping.impulses(profile, m)
        expected = amplitudes @ times + (duration - times[-1]) / 2
    assert shaping.mean_time(a) == pytest.approx(expected, abs=1e-15)


@pytest.mark.parametrize("r", [0.1, 0.25, 0.5])
def test_s_curve_has_continuous_acceleration(r):
    w, duration = 0.9, 0.4
    drive = shaping.stop_drive(shaping.shape("s-curve", duration, jerk_fraction=r), w, 0.3)
    peak = w / ((1.0 - r) * duration)
    for t in drive.breakpoints:  # q, q' and q'' all continuous; the jerk jumps
        left, right = drive(t, t - 1e-9), drive(t)
        np.testing.assert_allclose(left, right, rtol=0, atol=1e-12 * peak)
    t = np.linspace(0.3, 0.3 + duration, 2001)
    qdd = drive(t)[2]
    assert qdd.min() == pytest.approx(-peak, rel=1e-12) and qdd.max() <= 0.0
    assert len(drive.breakpoints) == (3 if r == 0.5 else 4)  # brake start, jerk phases, stop
    jerk = np.diff(qdd) / np.diff(t)  # piecewise constant: ±peak/(r·T) or 0
    np.testing.assert_allclose(np.abs(jerk)[np.abs(jerk) > 1e-6], peak / (r * duration), rtol=1e-6)


def mean_time_shift(profile: str, m: Mode) -> float:
    """s, τ̄ - T/2 of a shape, whatever its duration T (analytic): 0 for the symmetric shapes;
    ZV: T_b/2 + K·h/(1 + K) - T/2 with T_b = T - h, h = π/ω_d, = -h(1 - K)/(2(1 + K)); ZVD:
    T_b/2 + 2K(1 + K)h/(1 + K)² - T/2 with T_b = T - 2h, = -h(1 - K)/(1 + K)."""
    K = math.exp(-m.zeta * math.pi / math.sqrt(1.0 - m.zeta**2))
    h = m.damped_half_period
    return {"zv": -h * (1 - K) / (2 * (1 + K)), "zvd": -h * (1 - K) / (1 + K)}.get(profile, 0.0)


@pytest.mark.parametrize("profile", shaping.PROFILES)
@pytest.mark.parametrize("duration", [0.15, 0.47669, 0.9])
def test_stops_keep_speeds_and_final_pose_and_shift_the_braking_start(scenario, mode, profile, duration):
    """Against the paper's braking of the same duration: phase-A speed and final pose equal,
    braking start later by T/2 - τ̄, distance covered during the stop w·(τ̄ - T/2) apart."""
    case = shaping.shaped_scenario(scenario, profile, duration, mode=mode)
    paper = scenario.with_braking(duration)
    shift = mean_time_shift(profile, mode)
    assert shaping.mean_time(shaping.shape(profile, duration, mode=mode)) == pytest.approx(
        duration / 2 + shift, abs=1e-15
    )
    assert case.t_brake - paper.t_brake == pytest.approx(-shift, abs=1e-15)
    assert case.t_stop == pytest.approx(case.t_brake + duration, abs=1e-15)
    assert case.t_end - case.t_stop == pytest.approx(scenario.t_end - scenario.t_stop, abs=1e-12)
    for j, braking in paper.drives.items():
        drive = case.drives[j]
        w, start = braking.speed, braking.start
        assert drive(0.0) == (pytest.approx(start, abs=1e-15), w, 0.0)  # phase A as the paper's
        assert drive(case.t_brake, case.t_brake - 1e-9)[1] == pytest.approx(w, rel=1e-14)
        during = drive(case.t_stop)[0] - drive(case.t_brake)[0]
        paper_during = braking(paper.t_stop)[0] - braking(paper.t_brake)[0]  # w·T/2
        assert during - paper_during == pytest.approx(w * shift, rel=0, abs=1e-14)
        assert drive(case.t_end)[0] == pytest.approx(braking(paper.t_end)[0], rel=0, abs=1e-14)  # final pose
        assert drive(case.t_stop)[1:] == (0.0, 0.0)


def test_zv_and_zvd_cover_less_during_the_stop_at_the_papers_optimum(mode):
    """docs/shaping.md's figures: joint 3 (π/2 rad/s) at T = 0.4767 s covers 1.22e-4 rad (ZV)
    and 2.44e-4 rad (ZVD) less while stopping than the paper's braking (then more before)."""
    w = math.pi / 2
    assert w * mean_time_shift("zv", mode) == pytest.approx(-1.22e-4, abs=5e-7)
    assert w * mean_time_shift("zvd", mode) == pytest.approx(-2.44e-4, abs=5e-7)


def test_constant_shape_is_the_papers_braking(scenario):
    case = shaping.shaped_scenario(scenario, "constant", 0.509)
    for j, braking in scenario.drives.items():
        np.testing.assert_allclose(case.drives[j].pieces[:2], braking.pieces[:2], rtol=1e-15, atol=1e-16)
    assert case.t_brake == scenario.t_brake and case.t_stop == pytest.approx(scenario.t_stop, abs=1e-15)
    # the same motion to round-off: the same residual (5.049 mm) to 1e-10
    vib = scenario.residual(scenario.simulate())
    assert shaping.residual(case) == pytest.approx(vib.tip_range, rel=1e-10)


def test_first_mode_and_stiffness_change(scenario, mode):
    modes = scenario.modes()
    assert mode.omega == pytest.approx(2 * math.pi * modes.frequencies_hz[0], rel=1e-15)
    assert mode.omega / (2 * math.pi) == pytest.approx(12.587, abs=1e-3) and 0 < mode.zeta < 0.01
    soft = perturbed_scenario(scenario, 0.9)  # the soft beam of compare_stops
    sde = scenario.model.stiffness > 0
    np.testing.assert_array_equal(soft.model.stiffness[sde], 0.9 * scenario.model.stiffness[sde])
    np.testing.assert_array_equal(soft.model.stiffness[~sde], 0.0)
    # a beam's frequencies go as √k (gravity's share of the stiffness shifts it by < 1e-3)
    assert shaping.first_mode(soft).omega == pytest.approx(math.sqrt(0.9) * mode.omega, rel=1e-3)


def rigid():
    """The planar scenario with no spring-damper joint: nothing to perturb."""
    sc = planar()
    return dataclasses.replace(sc, model=sc.model.with_spring_dampers(stiffness=np.zeros(sc.model.n)))


def test_peak_decelerations_per_joint_type():
    """The gantry brakes a prismatic track (0.5 m/s) and a revolute yaw (π/4 rad/s): each type's
    peak on its own, in its own unit, never the larger of m/s and rad/s."""
    gantry = load_scenario("gantry")
    m, T = MODES[0], 0.4
    peaks = shaping.peak_decelerations(gantry, T, mode=m)
    assert list(peaks) == ["revolute", "prismatic"] and shaping.UNITS["prismatic"] == "m/s²"
    h = m.damped_half_period
    per_speed = np.array([1 / T, 4 / (3 * T), 1 / (T - h), 1 / (T - 2 * h)])
    np.testing.assert_allclose(peaks["revolute"], math.pi / 4 * per_speed, rtol=1e-12)
    np.testing.assert_allclose(peaks["prismatic"], 0.5 * per_speed, rtol=1e-12)
    short = shaping.peak_decelerations(planar(), 0.06, profiles=("constant", "zvd"), mode=m)
    assert list(short) == ["revolute"] and math.isnan(short["revolute"][1])  # ZVD cannot be 0.06 s short


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda m: shaping.shape("trapezoid", 0.5), "stop profile must be one of constant, s-curve, zv, zvd"),
        (lambda m: shaping.shape("zv", 0.5), "a 'zv' stop needs the design `mode`"),
        (lambda m: shaping.shape("zvd", 0.07, mode=m), "a 'zvd' stop must last more than 0.07944"),
        (lambda m: shaping.shape("constant", math.nan), "`duration` must be a finite number"),
        (lambda m: shaping.shape("constant", 0.0), "must last more than 0 s"),
        (lambda m: shaping.shape("s-curve", 0.5, jerk_fraction=0.6), "`jerk_fraction` must be in (0, 0.5]"),
        (lambda m: shaping.impulses("zvdd", m), "'zv' or 'zvd'"),
        (lambda m: shaping.stop_drive([1.0], 1.0, 0.1), "`deceleration` must be a scalar PPoly"),
        (
            lambda m: shaping.stop_drive(shaping.shape("constant", 0.5), 1.0, -0.1),
            "`t_brake` must be a finite number ≥",
        ),
        (lambda m: shaping.stop_drive(shaping.shape("constant", 0.5), True, 0.1), "`speed` must be a finite number"),
        (lambda m: shaping.stop_drive(shaping.shape("constant", 0.5), math.inf, 0.1), "`speed` must be a finite"),
        (lambda m: shaping.shaped_scenario(planar(), "constant", 2.5), "it would start before t = 0"),
        (
            lambda m: shaping.shaped_scenario(
                dataclasses.replace(planar(), drives={0: Locked(), 1: Locked(), 2: Locked()}), "constant", 0.5
            ),
            "has no braking drive",
        ),
        (lambda m: shaping.compare_stops(planar(), [0.4, 0.3, 0.5]), "finite values (s), at least 3, increasing"),
        (lambda m: shaping.compare_stops(planar(), [0.4, 0.5]), "finite values (s), at least 3, increasing"),
        (lambda m: shaping.compare_stops(planar(), "0.4 0.5 0.6"), "`durations` must be a non-empty 1-D sequence"),
        (lambda m: shaping.compare_stops(planar(), [0.0, 0.3, 0.5]), "`durations` must be > 0 s"),
        (lambda m: shaping.compare_stops(planar(), [0.03, 0.05, 0.07]), "a 'zvd' stop must last more than"),
        (lambda m: shaping.compare_stops(planar(), [0.3, 0.4, 0.5], stiffness_error=1.5), "`stiffness_error`"),
        (lambda m: shaping.compare_stops(rigid(), [0.3, 0.4, 0.5]), "has no spring-damper joint"),
        (lambda m: shaping.compare_stops(planar(), [0.3, 0.4, 0.5], profiles=("zx",)), "stop profile must be one of"),
    ],
)
def test_bad_input_is_a_model_error(mode, call, message):
    with pytest.raises(ModelError) as info:
        call(mode)
    assert message in str(info.value)


# --------------------------------------------------------------------------------------
# The comparison and the CLI


DURATIONS = [0.40, 0.45, 0.50]


@pytest.fixture(scope="module")
def comparison(scenario):
    """The comparison on three durations around the paper's optimum (~100 simulations, ~5 s)."""
    return shaping.compare_stops(scenario, DURATIONS)


@pytest.mark.slow
def test_comparison_table(comparison):
    c = comparison
    assert c.profiles == shaping.PROFILES and c.curves.shape == (4, 3, 3) and np.isfinite(c.curves).all()
    # the reference: the paper's constant braking at its optimum near 0.509 s (docs/report.md)
    assert c.reference_duration == pytest.approx(0.47669, abs=2e-5)
    assert c.at_reference[0, 0] == pytest.approx(0.2464e-3, rel=1e-3)
    for i in range(4):  # each best is no worse than the grid and than the reference
        assert c.at_best[i, 0] <= min(c.curves[i, 0].min(), c.at_reference[i, 0])
        assert DURATIONS[0] <= c.best_duration[i] <= DURATIONS[-1]
    zv, zvd = c.at_reference[2], c.at_reference[3]
    # shaped stops: far below the tuned constant braking on the nominal beam, and ZVD's worst
    # case over ±10 % stiffness far below the constant braking's and ZV's
    assert zv[0] < 0.1 * c.at_reference[0, 0] and zvd[0] < 0.1 * c.at_reference[0, 0]
    assert zvd[1:].max() < 0.2 * zv[1:].max() and zv[1:].max() < 0.2 * c.at_reference[0, 1:].max()
    # the price of shaping at equal duration: harder braking (constant: w/T; S-curve 4/3 of it;
    # ZV, ZVD: w/T_b, the boxes overlapping, T_b = T - π/ω_d resp. T - 2π/ω_d)
    w, T, half = math.pi / 2, c.reference_duration, c.mode.damped_half_period
    assert list(c.reference_peak) == ["revolute"]  # the planar robot's joints are all revolute
    np.testing.assert_allclose(
        c.reference_peak["revolute"], [w / T, 4 * w / (3 * T), w / (T - half), w / (T - 2 * half)], rtol=1e-12
    )
    rows = c.rows()
    assert [r["profile"] for r in rows] == list(shaping.PROFILES)
    assert rows[1]["reference_peak_deceleration_rad_s2"] == c.reference_peak["revolute"][1]
    assert not any("m_s2" in key for key in rows[0])
    assert rows[3]["reference_k+10%_mm"] == pytest.approx(1e3 * zvd[2], rel=1e-15)


def read_csv(path) -> list[dict]:
    """Rows of a CSV written by the CLI (after its `#` metadata lines)."""
    with open(path) as fh:
        return list(csv.DictReader(line for line in fh if not line.startswith("#")))


def test_cli_writes_table_curves_and_plot(comparison, scenario, tmp_path, monkeypatch, capsys):
    """The CLI around :func:`compare_stops` (replaced by the fixture's result, its arguments checked)."""
    calls = []

    def fake(sc, times, **options):
        calls.append((sc, times, options))
        return comparison

    monkeypatch.setattr("rfemb.cli._stops.compare_stops", fake)
    out = tmp_path / "shapes"
    assert (
        main(
            [
                "compare-stops",
                "--from",
                "0.4",
                "--to",
                "0.5",
                "--step",
                "0.05",
                "--jerk-fraction",
                "0.3",
                "--stiffness-error",
                "5",
                "--out",
                str(out),
                "--json",
            ]
        )
        == 0
    )
    ((sc, times, options),) = calls
    np.testing.assert_allclose(times, DURATIONS, rtol=1e-15)
    assert options["jerk_fraction"] == 0.3 and options["stiffness_error"] == 0.05
    assert sc.name == "planar" and sc.damping == 1.0 and sc.braking_time == pytest.approx(0.509)
    data = json.loads(capsys.readouterr().out)
    assert data["files"] == [(out / n).as_posix() for n in ("shaping.csv", "shaping_curves.csv", "shaping.png")]
    assert (out / "shaping.png").stat().st_size > 10_000
    table = read_csv(out / "shaping.csv")
    assert [r["profile"] for r in table] == list(shaping.PROFILES)
    for row, want in zip(table, data["table"]):
        assert float(row["reference_mm"]) == pytest.approx(want["reference_mm"], rel=1e-9)
        assert float(row["best_duration_s"]) == pytest.approx(want["best_duration_s"], rel=1e-9)
    curves = read_csv(out / "shaping_curves.csv")
    np.testing.assert_allclose([float(r["zvd_mm"]) for r in curves], 1e3 * comparison.curves[3, 0], rtol=1e-9)
    assert data["curves"]["constant_k-10%_mm"] == pytest.approx(list(1e3 * comparison.curves[0, 1]), rel=1e-12)


def test_cli_prints_the_table(comparison, monkeypatch, capsys):
    monkeypatch.setattr("rfemb.cli._stops.compare_stops", lambda *a, **k: comparison)
    assert main(["compare-stops", "planar", "--from", "0.4", "--to", "0.5", "--step", "0.05"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("first mode 12.587") and "0.47669 s" in lines[1]
    assert [line.split()[0] for line in lines[3:7]] == list(shaping.PROFILES)
    assert float(lines[3].split()[2]) == pytest.approx(1e3 * comparison.at_reference[0, 0], rel=1e-3)


def test_cli_prints_peaks_per_joint_type(comparison, monkeypatch, capsys):
    """A comparison braking revolute and prismatic joints: one peak column per unit."""
    both = dataclasses.replace(
        comparison,
        reference_peak={
            "revolute": comparison.reference_peak["revolute"],
            "prismatic": np.array([0.5, 0.6, 0.7, math.nan]),
        },
    )
    monkeypatch.setattr("rfemb.cli._stops.compare_stops", lambda *a, **k: both)
    assert main(["compare-stops", "--from", "0.4", "--to", "0.5", "--step", "0.05"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[2].split()[1:3] == ["rad/s²", "m/s²"]
    assert lines[4].split()[:3] == ["s-curve", f"{both.reference_peak['revolute'][1]:.4g}", "0.6"]
    assert lines[6].split()[2] == "nan"
    assert lines[7] == "peak deceleration of the fastest braked revolute joint (rad/s²) and prismatic joint (m/s²)"


def test_cli_set_overrides_the_model(comparison, tmp_path, monkeypatch, capsys):
    """--set KEY=VALUE as the model commands; the plot says what the stops share."""
    seen, titles = [], []
    monkeypatch.setattr("rfemb.cli._stops.compare_stops", lambda sc, *a, **k: seen.append(sc) or comparison)
    monkeypatch.setattr("rfemb.cli._stops.plot", lambda path, c, title: titles.append(title))
    assert (
        main(
            [
                "compare-stops",
                "planar",
                "--set",
                "braking.time=0.3",
                "--set",
                "beams[0].stiffness_scale=1.1",
                "--from",
                "0.4",
                "--to",
                "0.5",
                "--step",
                "0.05",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    (sc,) = seen
    assert sc.braking_time == 0.3
    np.testing.assert_allclose(sc.model.stiffness[3:], 1.1 * planar().model.stiffness[3:], rtol=1e-15)
    assert titles == ["planar, c = 1 N·m·s/rad: residual vibration after stops with the same speeds and final pose"]


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--set", "braking.time"], "--set: expected KEY=VALUE"),
        (["--set", "beams[0].stifness_scale=1.1"], "stifness_scale"),
        (["--from", "0.5", "--to", "0.4"], "--from A --to B must satisfy 0 < A < B"),
        (["--from", "0", "--to", "0.4"], "0 < A < B"),
        (["--step", "-0.1"], "--step must be > 0"),
        (["--step", "abc"], "--step must be a number"),
        (["--from", "0.4", "--to", "0.45", "--step", "0.05"], "at least 3 needed"),
        (["--step", "1e-5"], "at most 2000"),
        (["--jerk-fraction", "0.7"], "--jerk-fraction must be in (0, 0.5]"),
        (["--stiffness-error", "0"], "--stiffness-error must be a percentage in (0, 100)"),
        (["--damping", "-1"], "damping"),
        (["cylinder"], "unknown model"),
        (["--to", "2.5"], "it would start before t = 0"),
        (["--out", "pyproject.toml"], "exists and is not a directory"),
    ],
)
def test_cli_bad_input_is_one_line(argv, fragment, capsys, monkeypatch, tmp_path):
    (tmp_path / "pyproject.toml").write_text("")
    monkeypatch.chdir(tmp_path)
    assert_one_line_error(["compare-stops", *argv], fragment, capsys)
