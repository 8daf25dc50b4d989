"""`rfemb modes`, `rfemb sweep`, `rfemb optimize` and the extra `simulate --json` keys:
DESIGN §4 output contracts, files written, one-line errors with exit status 2."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

from conftest import assert_one_line_error
from rfemb.cli import main


def run_json(argv) -> dict:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(argv + ["--json"])
    assert status == 0
    return json.loads(out.getvalue())


# -- modes --------------------------------------------------------------------------------
def test_modes_planar_json():
    data = run_json(["modes", "planar"])
    f = np.array(data["frequencies_hz"])
    assert data["pose"] == "final" and f.size == 10 and np.all(np.diff(f) > 0)
    np.testing.assert_allclose(data["periods_s"], 1 / f, rtol=1e-15)
    assert len(data["damping_ratios"]) == 10 and 0 < data["damping_ratios"][0] < 0.01
    # measured 12.5874, 79.333, 223.24 Hz; Euler-Bernoulli with EI = k·Δ = 1586.5 N·m²,
    # ρA = 3.15 kg/m: 12.558, 78.70, 220.37 Hz (the RFE chain is 0.23-1.3 % stiffer)
    np.testing.assert_allclose(f[:3], [12.5874, 79.333, 223.24], rtol=1e-4)
    eb = np.array(data["euler_bernoulli_hz"])
    np.testing.assert_allclose(eb[:3], [12.5584, 78.702, 220.37], rtol=1e-4)
    assert data["euler_bernoulli"]["EI_Nm2"] == pytest.approx(1586.5)
    assert data["euler_bernoulli"]["mass_per_length_kg_m"] == pytest.approx(3.15)
    assert np.all(np.array(data["euler_bernoulli_relative_difference"][:3]) > 0)


def test_modes_spatial_initial_pose_pairs():
    data = run_json(["modes", "spatial", "--pose", "initial"])
    assert data["pose"] == "initial" and data["t_s"] == 0.0 and len(data["frequencies_hz"]) == 16
    eb = data["euler_bernoulli_hz"]
    assert eb[0] == eb[1] and data["euler_bernoulli"]["bending_planes"] == 2
    # the lowest pair: 5.5726 and 5.5743 Hz at speed (5.5786 stopped); EB 5.5585 Hz
    assert data["frequencies_hz"][0] == pytest.approx(5.5726, rel=1e-4)


def test_modes_export(tmp_path):
    path = tmp_path / "planar.npz"
    data = run_json(["modes", "planar", "--damping", "5", "--export", str(path)])
    assert data["export"] == str(path) and data["damping"] == 5.0
    z = np.load(path)
    M, C, K, A = z["M"], z["C"], z["K"], z["A"]
    nf = M.shape[0]
    Minv = np.linalg.inv(M)
    expected = np.block([[np.zeros((nf, nf)), np.eye(nf)], [-Minv @ K, -Minv @ C]])
    np.testing.assert_allclose(A, expected, rtol=1e-12, atol=1e-9)
    assert z["B"].shape == (2 * nf, 3) and z["C_out"].shape == (3 + nf, 2 * nf) and z["D"].shape == (3 + nf, 3)
    assert list(z["outputs"][:3]) == ["tip_x", "tip_y", "tip_z"] and list(z["free_joints"]) == list(range(4, 14))
    # the SDE dampers: c = 5 on the diagonal of C (gyroscopic terms vanish at rest)
    np.testing.assert_allclose(np.diag(C), 5.0, rtol=1e-6)
    np.testing.assert_allclose(
        np.sqrt(np.linalg.eigvals(-A[nf:, :nf]).real.min()) / (2 * np.pi), data["frequencies_hz"][0], rtol=1e-8
    )
    assert not list(tmp_path.glob(".*.tmp"))  # atomic: no temporary left behind


# -- sweep --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def planar_sweep(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep")
    csv, png = folder / "sweep.csv", folder / "sweep.png"
    data = run_json(
        ["sweep", "planar", "--from", "0.44", "--to", "0.52", "--num", "41", "--out", str(csv), "--plot", str(png)]
    )
    return data, csv, png


@pytest.mark.slow
def test_sweep_json_contract(planar_sweep):
    data, _, _ = planar_sweep
    assert data["n_cases"] == 41 and len(data["cases"]) == 41 and data["wall_time_s"] > 0
    b = [c["braking_time"] for c in data["cases"]]
    np.testing.assert_allclose(b, np.linspace(0.44, 0.52, 41), rtol=1e-15)
    case = data["cases"][20]
    assert set(case) >= {"braking_time", "residual_tip_range_mm", "residual_joint_range_mrad"}
    assert set(case["residual_joint_range_mrad"]) == {"4"}
    # the scenario's default case 0.509 s is not in the grid; 0.51 s leaves ~5 mm, and the
    # local minimum near 6·T₁ = 0.4767 s is found on the 2 ms grid (0.476 s, 0.30 mm)
    minima = data["local_minima"]
    assert len(minima) == 1 and minima[0]["braking_time"] == pytest.approx(0.476, abs=1e-9)
    assert minima[0]["residual_tip_range_mm"] < 0.1 * max(c["residual_tip_range_mm"] for c in data["cases"])
    assert data["modal_estimates_s"] == pytest.approx([6 * data["first_period_s"]])


def test_sweep_csv_and_plot(planar_sweep):
    data, csv, png = planar_sweep
    lines = csv.read_text().splitlines()
    comments = [line for line in lines if line.startswith("#")]
    assert any("n_cases" in line for line in comments)
    header = lines[len(comments)].split(",")
    assert header == ["braking_time", "residual_tip_range_mm", "residual_joint_range_mrad_4", "method"]
    rows = lines[len(comments) + 1 :]
    assert len(rows) == 41
    table = np.loadtxt(csv, delimiter=",", comments="#", skiprows=len(comments) + 1, usecols=(0, 1, 2))
    np.testing.assert_allclose(table[:, 1], [c["residual_tip_range_mm"] for c in data["cases"]], rtol=1e-11)
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sweep_jobs_give_identical_numbers():
    argv = ["sweep", "planar", "--from", "0.30", "--to", "0.70", "--step", "0.01"]
    one, two = run_json(argv + ["--jobs", "1"]), run_json(argv + ["--jobs", "2"])
    assert one["n_cases"] == 41 and one["cases"] == two["cases"]  # bit for bit: same chunks


def test_sweep_spatial_small():
    data = run_json(["sweep", "spatial", "--from", "1.9", "--to", "2.0", "--num", "2"])
    assert data["n_cases"] == 2 and set(data["cases"][0]["residual_joint_range_mrad"]) == {"6", "7"}
    # DESIGN §3 spatial default 2.0 s: 3.597 mm (also `rfemb simulate spatial`)
    assert data["cases"][1]["residual_tip_range_mm"] == pytest.approx(3.5967, rel=1e-3)


# -- optimize -----------------------------------------------------------------------------
OPTIMIZE_KEYS = {
    "braking_time",
    "residual_tip_range_mm",
    "estimate_s",
    "baseline_braking_time",
    "baseline_residual_tip_range_mm",
    "reduction_factor",
    "n_simulations",
    "wall_time_s",
}


def test_optimize_planar_json():
    data = run_json(["optimize", "planar"])
    assert data.keys() >= OPTIMIZE_KEYS
    assert data["baseline_braking_time"] == 0.509 and data["mode_number"] == 6
    assert abs(data["braking_time"] - data["estimate_s"]) < 1e-3  # planar: within 1 ms of 6·T₁
    assert data["reduction_factor"] == pytest.approx(
        data["baseline_residual_tip_range_mm"] / data["residual_tip_range_mm"], rel=1e-12
    )
    assert data["reduction_factor"] > 10 and "6·T₁" in data["explanation"]


def test_optimize_joint_objective_with_range():
    data = run_json(["optimize", "planar", "--damping", "5", "--range", "0.5", "0.6", "--objective", "joint:4"])
    assert data["objective"] == "joint:4" and data["objective_unit"] == "mrad"
    assert 0.5 <= data["braking_time"] <= 0.6 and data["mode_number"] == 7  # 7·T₁ = 0.5561 s
    assert data["reduction_factor"] == pytest.approx(data["baseline_objective_value"] / data["objective_value"])


@pytest.mark.slow
def test_optimize_spatial_json():
    data = run_json(["optimize", "spatial"])
    assert data.keys() >= OPTIMIZE_KEYS and data["baseline_braking_time"] == 2.0
    # the minimum nearest 2 s lies ~49 ms above 11·T₁ = 1.9718 s: the speed's own load
    # (centrifugal, ~1 g on the beam) fades during braking; see the explanation
    assert data["mode_number"] == 11 and 1.99 < data["braking_time"] < 2.06
    assert data["reduction_factor"] >= 1.0 and data["speed_deflection_mm"] > data["decel_deflection_mm"]


# -- simulate: the vibration report keys --------------------------------------------------
def test_simulate_report_keys():
    data = run_json(["simulate", "planar", "--braking", "0.4767"])
    for key in (
        "residual_tip_ptp_mm",
        "residual_tip_rms_mm",
        "residual_tip_displacement_ptp_mm",
        "residual_tip_displacement_rms_mm",
        "residual_joint_rms_mrad",
        "decay_rate_per_s",
        "peak_driving_torque_Nm",
        "peak_bending_moment_Nm",
        "tip_equilibrium_m",
    ):
        assert key in data, key
    # sampled (1e-4 s) vs exact extrema of the vertical coordinate
    assert data["residual_tip_ptp_mm"]["y"] == pytest.approx(data["residual_tip_range_mm"], rel=1e-4)
    assert data["decay_rate_per_s"] == pytest.approx(data["modal_decay_rate_per_s"], rel=0.05)
    assert set(data["peak_driving_torque_Nm"]) == {"1", "2", "3"}


# -- bad input ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["modes", "cylinder"], "unknown model"),
        (["modes", "planar", "--pose", "middle"], "--pose"),
        (["modes", "planar", "--damping", "-1"], "damping"),
        (["modes", "planar", "--export", "/nonexistent-dir/m.npz"], "--export"),
        (["sweep", "planar", "--from", "0.5", "--to", "0.4", "--num", "3"], "--from must be < --to"),
        (["sweep", "planar", "--from", "0.4", "--to", "0.5", "--step", "0"], "--step"),
        (["sweep", "planar", "--from", "0.4", "--to", "0.5", "--num", "1"], "--num"),
        (["sweep", "planar", "--from", "0.4", "--to", "0.5"], "--step"),
        (["sweep", "planar", "--from", "0.4", "--to", "0.5", "--step", "0.1", "--num", "3"], "not allowed"),
        (["sweep", "planar", "--from", "0", "--to", "0.5", "--num", "3"], "(0, 2]"),
        (["sweep", "planar", "--from", "1.5", "--to", "2.1", "--num", "3"], "(0, 2]"),
        (["sweep", "spatial", "--from", "3", "--to", "4.5", "--num", "3"], "(0, 4]"),
        (["sweep", "planar", "--from", "0.4", "--to", "0.5", "--step", "1e-9"], "at most"),
        (["sweep", "planar", "--from", "0.4", "--to", "0.5", "--num", "3", "--jobs", "0"], "--jobs"),
        (["sweep", "planar", "--from", "0.4", "--to", "0.5", "--num", "3", "--out", "/nonexistent-dir/s.csv"], "--out"),
        (
            ["sweep", "planar", "--from", "0.4", "--to", "0.5", "--num", "3", "--plot", "/nonexistent-dir/s.png"],
            "--plot",
        ),
        (["sweep", "planar", "--from", "0.4", "--to", "0.5", "--num", "3", "--plot", "s.xyz"], "image format"),
        (["sweep", "planar", "--from", "abc", "--to", "0.5", "--num", "3"], "--from"),
        (["optimize", "planar", "--near", "0"], "--near"),
        (["optimize", "planar", "--near", "2.5"], "--near"),
        (["optimize", "planar", "--range", "0.6", "0.5"], "--range"),
        (["optimize", "planar", "--near", "0.5", "--range", "0.4", "0.6"], "not allowed"),
        (["optimize", "planar", "--objective", "joint:1"], "free SDE joint"),
        (["optimize", "planar", "--objective", "joint:14"], "free SDE joint"),
        (["optimize", "planar", "--objective", "elbow"], "--objective"),
        (["optimize", "planar", "--max-decel", "-1"], "--max-decel"),
        (["optimize", "planar", "--max-torque", "0"], "--max-torque"),
        (["optimize", "planar", "--max-decel", "1", "--range", "0.4", "0.6"], "no braking length"),
    ],
)
def test_bad_input_is_one_line_exit_2(argv, fragment, capsys):
    assert_one_line_error(argv, fragment, capsys)
