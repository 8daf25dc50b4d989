"""Every command that writes keeps an existing output untouched when the run fails, and
leaves nothing behind in the output folder (docs/limits.md, "Files")."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

import rfemb.cli._robustness
import rfemb.cli._stops
import rfemb.cli._sweep
from conftest import assert_one_line_error
from rfemb._errors import SimulationError
from rfemb.cli import main

SMALL = """format = 1
name = "small"
gravity = [0.0, -9.81, 0.0]

[[joints]]
name = "j"
type = "revolute"
axis = "z"
mass = 1.0

[[beams]]
parent = "j"
length = 0.5
damping = { per_sde = 0.5 }

[beams.elements]
sde_positions = [0.125, 0.375]
masses = [0.1, 0.2, 0.1]
perpendicular = [1e-5, 1e-5, 1e-5]
axial = [0.0, 0.0, 0.0]
stiffness = 200.0

[[drives]]
joint = "j"
type = "polynomial"
breaks = [0.0, 0.2]
coefficients = [[0.0, 0.0, 7.5, -25.0]]    # 0.1 rad in 0.2 s, at rest at both ends

[simulation]
settle = 0.2
"""
"""A locked-joint-like model whose commands take a fraction of a second: one joint turning
0.1 rad, a 0.5 m beam of 2 sections."""

OLD = b"an earlier output\n"


def folder_with(tmp_path, *names):
    """A folder holding `names`, each with the bytes OLD; returns (folder, paths)."""
    out = tmp_path / "out"
    out.mkdir()
    for name in names:
        (out / name).write_bytes(OLD)
    return out, [out / name for name in names]


def assert_untouched(folder, paths):
    assert sorted(p.name for p in folder.iterdir()) == sorted(p.name for p in paths), "something was left behind"
    for p in paths:
        assert p.read_bytes() == OLD, p


def quiet(argv) -> int:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return main(argv)


def disk_full(*args, **kwargs):
    raise OSError(28, "No space left on device")


@pytest.fixture
def small(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    return path


def half_written(write):
    """`write(path, ...)` that writes some bytes to its path, then fails as a full disk would."""

    def failing(path, *args, **kwargs):
        with open(path, "wb") as fh:
            fh.write(b"partial")
        disk_full()

    return failing


@pytest.mark.parametrize("suffix", ["csv", "npz"])
def test_simulate_out(tmp_path, small, monkeypatch, suffix):
    import rfemb.io._results as results

    folder, paths = folder_with(tmp_path, f"run.{suffix}")
    assert quiet(["simulate", str(small), "--out", str(paths[0])]) == 0  # the model runs: the writer is reached
    assert paths[0].read_bytes() != OLD
    paths[0].write_bytes(OLD)
    monkeypatch.setitem(results._WRITERS, suffix, half_written(results._WRITERS[suffix]))
    assert quiet(["simulate", str(small), "--out", str(paths[0])]) == 2
    assert_untouched(folder, paths)


def test_modes_export(tmp_path, small, monkeypatch):
    folder, paths = folder_with(tmp_path, "linear.npz")

    def failing_savez(fh, **arrays):
        fh.write(b"partial")
        disk_full()

    monkeypatch.setattr(np, "savez", failing_savez)
    assert quiet(["modes", str(small), "--export", str(paths[0])]) == 2
    assert_untouched(folder, paths)


def test_export_mjcf(tmp_path, small, monkeypatch):
    import pathlib

    folder, paths = folder_with(tmp_path, "model.xml")
    real = pathlib.Path.write_text

    def failing(self, text, *args, **kwargs):
        real(self, text[:10], *args, **kwargs)
        disk_full()

    monkeypatch.setattr(pathlib.Path, "write_text", failing)
    assert quiet(["export", str(small), "--mjcf", str(paths[0])]) == 2
    assert_untouched(folder, paths)


def test_sweep_out_failing_after_its_first_chunk(tmp_path, monkeypatch):
    """Rows of the first chunk were written when the second fails: the old table stays."""
    folder, paths = folder_with(tmp_path, "sweep.csv")
    real, calls = rfemb.cli._sweep.braking_sweep, []

    def second_fails(scenario, times):
        calls.append(times.size)
        if len(calls) == 2:
            raise SimulationError("injected", 1.0, np.zeros(1), np.zeros(1))
        return real(scenario, times)

    monkeypatch.setattr(rfemb.cli._sweep, "braking_sweep", second_fails)
    argv = ["sweep", "planar", "--from", "0.46", "--to", "0.48", "--num", str(rfemb.cli._sweep.CHUNK + 1)]
    assert quiet([*argv, "--out", str(paths[0])]) == 1
    assert calls == [rfemb.cli._sweep.CHUNK, 1]
    assert_untouched(folder, paths)


@pytest.mark.slow
def test_compare_stops_out_is_all_or_nothing(tmp_path, monkeypatch):
    """The two CSV files are written, then the plot fails: neither replaces its old file."""
    names = (rfemb.cli._stops.CSV_NAME, rfemb.cli._stops.CURVES_NAME, rfemb.cli._stops.PNG_NAME)
    folder, paths = folder_with(tmp_path, *names)
    monkeypatch.setattr(rfemb.cli._stops, "plot", half_written(None))
    argv = ["compare-stops", "planar", "--from", "0.40", "--to", "0.50", "--step", "0.05", "--out", str(folder)]
    assert quiet(argv) == 2
    assert_untouched(folder, paths)


def test_a_new_output_folder_is_not_created_for_bad_input(tmp_path, capsys):
    for argv in (
        ["compare-stops", "planar", "--set", "braking.time=-1", "--out"],
        ["stiffness-study", "--scales", "-1", "--out"],
    ):
        assert main([*argv, str(tmp_path / "new")]) == 2
        assert not (tmp_path / "new").exists()
    capsys.readouterr()
    assert_one_line_error(["compare-stops", "planar", "--out", str(tmp_path / "x") + "\0"], "NUL character", capsys)


@pytest.mark.slow
def test_stiffness_study_out_is_all_or_nothing(tmp_path, monkeypatch):
    names = (rfemb.cli._robustness.CSV_NAME, rfemb.cli._robustness.PNG_NAME)
    folder, paths = folder_with(tmp_path, *names)
    monkeypatch.setattr(rfemb.cli._robustness, "plot_study", half_written(None))
    argv = ["stiffness-study", "--scales", "1", "--dampings", "1", "--longest", "0.6", "--out", str(folder)]
    assert quiet(argv) == 2
    assert_untouched(folder, paths)


def test_json_of_a_failed_write_is_not_printed(tmp_path, small, monkeypatch, capsys):
    """A failed --export prints one error line and no JSON (no half-reported run)."""
    folder, paths = folder_with(tmp_path, "linear.npz")
    monkeypatch.setattr(np, "savez", lambda fh, **arrays: disk_full())
    assert main(["modes", str(small), "--json", "--export", str(paths[0])]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.startswith("rfemb: error: No space left on device")
    with pytest.raises(json.JSONDecodeError):
        json.loads(captured.out)
