"""The `rfemb simulate` command: DESIGN §4 output contract and one-line input errors."""

from __future__ import annotations

import contextlib
import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import assert_one_line_error
from rfemb.cli import main

CONTRACT_KEYS = {
    "scenario",
    "braking_time",
    "damping",
    "t_brake_start",
    "t_stop",
    "residual_tip_range_mm",
    "residual_joint_range_mrad",
    "wall_time_s",
}


@pytest.fixture(scope="module")
def planar_run(tmp_path_factory):
    """One planar CLI run with --json and --out (shared: a run takes ~15 s)."""
    out = tmp_path_factory.mktemp("cli") / "planar.csv"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        status = main(["simulate", "planar", "--json", "--out", str(out)])
    return status, json.loads(stdout.getvalue()), out


def test_planar_json_contract(planar_run):
    status, data, _ = planar_run
    assert status == 0
    assert data.keys() >= CONTRACT_KEYS
    assert data["scenario"] == "planar" and data["braking_time"] == 0.509 and data["damping"] == 1.0
    # DESIGN §3: t_bo = T_eq - Δt_b/2, t_bf = T_eq + Δt_b/2 with T_eq = 1 s
    assert data["t_brake_start"] == pytest.approx(1.0 - 0.509 / 2, abs=1e-12)
    assert data["t_stop"] == pytest.approx(1.0 + 0.509 / 2, abs=1e-12)
    assert data["t_end"] == pytest.approx(data["t_stop"] + 1.5, abs=1e-12)
    assert set(data["residual_joint_range_mrad"]) == {"4"}
    assert data["residual_tip_range_mm"] > 0 and data["residual_joint_range_mrad"]["4"] > 0
    assert data["residual_window_s"][0] == pytest.approx(data["t_stop"] + 0.05)
    assert 0 < data["wall_time_s"] < 120


def test_planar_csv_columns(planar_run):
    _, data, out = planar_run
    text = out.read_text().splitlines()
    comments = [line for line in text if line.startswith("#")]
    assert any("braking_time" in line for line in comments)
    header = text[len(comments)].split(",")
    assert header[:17] == ["t"] + [f"q{i}" for i in range(1, 14)] + ["tip_x", "tip_y", "tip_z"]  # DESIGN §4: first
    table = np.loadtxt(out, delimiter=",", comments="#", skiprows=len(comments) + 1)
    t = table[:, 0]
    assert t[0] == 0.0 and t[-1] == pytest.approx(data["t_end"], abs=1e-12) and np.all(np.diff(t) > 0)
    # every driven joint ends at w_i·T_eq (DESIGN §3), to the CSV's 12 significant digits
    np.testing.assert_allclose(table[-1, 1:4], [math.pi / 4, math.pi / 4, math.pi / 2], rtol=1e-11)
    # tip at t = 0: joint 3 at (0, 0.5), beam of 1 m along +x, sagging by about the static
    # cantilever value w L⁴/(8 EI) = 3.15·9.81/(8·1586.5) = 2.4 mm (less: centrifugal effects)
    sag = 3.15 * 9.81 / (8 * 1586.5)
    assert table[0, 14] == pytest.approx(1.0, abs=1e-4)
    assert 0.5 * sag < 0.5 - table[0, 15] < 1.05 * sag


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["simulate", "cylinder"], "unknown model"),
        (["simulate", "planar", "--braking", "abc"], "--braking"),
        (["simulate", "planar", "--braking", "0"], "braking.time"),
        (["simulate", "planar", "--braking", "2.5"], "braking.time"),
        (["simulate", "spatial", "--braking", "4.01"], "braking.time"),
        (["simulate", "planar", "--damping", "-1"], "damping"),
        (["simulate", "planar", "--damping", "inf"], "--damping"),
        (["simulate", "planar", "--t-end", "1.2"], "t_end"),
        (["simulate", "planar", "--t-end", "1.32"], "first-mode period"),
        (["simulate", "planar", "--method", "Euler"], "--method"),
        (["simulate", "planar", "--rtol", "-1e-6"], "--rtol"),
        (["simulate", "planar", "--out", "/nonexistent-dir/x.csv"], "--out"),
        (["simulate", "planar", "--out", "."], "is a directory"),
        (["simulate", "spatial", "--t-end", "1e9"], "at most the stop + 100 s"),
        (["simulate", "planar", "--set", "simulation.settle=1e6"], "simulation.settle"),
        (["simulate"], "MODEL"),
        (["explode"], "invalid choice"),
    ],
)
def test_bad_input_is_one_line_exit_2(argv, fragment, capsys):
    assert_one_line_error(argv, fragment, capsys)


@pytest.mark.slow
def test_console_script_exit_status():
    """The installed `rfemb` script itself: exit 2 and one line, no traceback."""
    script = Path(sys.executable).with_name("rfemb")
    cmd = [str(script)] if script.exists() else [sys.executable, "-m", "rfemb.cli"]
    proc = subprocess.run(cmd + ["simulate", "planar", "--braking", "-3"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stdout == "" and len(proc.stderr.strip().splitlines()) == 1
    assert "Traceback" not in proc.stderr
