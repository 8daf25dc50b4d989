"""Result files (rfemb.io._results): round trips, the CSV contract of DESIGN §4, atomic writes,
errors on foreign files, and `rfemb simulate --out`."""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import io
import json
import os
import sys

import h5py
import numpy as np
import pytest

import rfemb
from conftest import assert_one_line_error
from rfemb._errors import ModelError
from rfemb.analysis import Scenario
from rfemb.cli import main
from rfemb.integrate import simulate
from rfemb.io import _results as results
from rfemb.io import atomic_path, load_result, save_result
from rfemb.model import Locked, TreeBuilder
from rfemb.paper import planar

SUFFIXES = (".csv", ".npz", ".h5", ".hdf5")
EXTRA = {"run": "a", "values": [1, 2.5, -0.1], "nested": {"k": None, "ok": True}, "note": "ΔT_b, ü"}
SHA = "0123456789abcdef" * 4


@pytest.fixture(scope="module")
def planar_run():
    """A short planar run: braking 0.1 s (stop at 1.05 s), simulated to 1.2 s (~1200 samples)."""
    scenario = planar(0.1, t_end=1.2)
    scenario = dataclasses.replace(
        scenario, source="models/planar.yaml", source_sha256=SHA, parameters={"sections": 10, "rfe": "modified"}
    )
    return scenario, scenario.simulate()


@pytest.fixture(scope="module")
def slider_run():
    """A model without a "tip" frame: a locked prismatic slider carrying a free spring pendulum,
    with frames "bob" and "a,b" (a name no CSV header can hold)."""
    b = TreeBuilder(gravity=(0.0, -9.81, 0.0))
    slider = b.prismatic("slider", parent=None, axis="x")
    arm = b.revolute("arm", parent=slider, axis="z", stiffness=50.0, damping=0.5)
    b.add_mass(slider, mass=1.0)
    b.add_mass(arm, mass=0.5, com=(0.3, 0.0, 0.0))
    b.add_frame("bob", arm, (0.3, 0.0, 0.0))
    b.add_frame("a,b", arm, (0.1, 0.0, 0.0))
    return simulate(b.compile(), {slider: Locked(0.1)}, 0.05)


def assert_same_samples(stored, result):
    """Every array exactly equal (float64 bit patterns: NPZ/HDF5 store them, CSV prints %.17g)."""
    for name in ("t", "q", "qd", "qdd", "driving_torques"):
        np.testing.assert_array_equal(getattr(stored, name), getattr(result, name), err_msg=name)
    assert stored.frames.keys() == result.frames.keys()
    for name, positions in result.frames.items():
        np.testing.assert_array_equal(stored.frame(name), positions, err_msg=name)
    np.testing.assert_array_equal(stored.driven, result.driven)
    assert stored.joint_names == result.model.names


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_round_trip_with_scenario(planar_run, tmp_path, suffix):
    scenario, result = planar_run
    before = datetime.datetime.now(datetime.UTC).replace(microsecond=0)
    path = save_result(tmp_path / f"run{suffix}", result, scenario, metadata=EXTRA)
    stored = load_result(path)
    assert_same_samples(stored, result)
    np.testing.assert_array_equal(stored.tip, result.frames["tip"])
    assert stored.tip_frame == "tip"
    assert stored.units["t"] == "s" and stored.units["frames"] == "m"
    assert stored.units["q"] == ["rad"] * 13 and stored.units["driving_torques"] == ["N·m"] * 3
    meta = stored.metadata
    created = datetime.datetime.fromisoformat(meta.pop("created"))
    assert created.tzinfo == datetime.UTC and before <= created <= datetime.datetime.now(datetime.UTC)
    assert meta == {
        "rfemb_version": rfemb.__version__,
        "scenario": "planar",
        "model_source": "models/planar.yaml",
        "model_sha256": SHA,
        "parameters": {
            "sections": 10,
            "rfe": "modified",
            "braking_time": 0.1,
            "damping": 1.0,
            "t_brake": scenario.t_brake,
            "t_stop": scenario.t_stop,
            "t_end": 1.2,
        },
        "solver": {
            "method": result.method,
            "fallback": result.fallback,
            "rtol": result.rtol,
            "atol": result.atol,
            "max_step": result.max_step,
            "sample_dt": result.sample_dt,
            "n_steps": result.n_steps,
            "nfev": result.nfev,
        },
        "status": "success",
        **EXTRA,
    }


@pytest.mark.parametrize("suffix", [".npz", ".h5"])
def test_round_trip_without_scenario(slider_run, tmp_path, suffix):
    """No scenario: no source, no parameters, no tip frame; prismatic units; NumPy metadata as plain JSON."""
    path = save_result(
        tmp_path / f"slider{suffix}", slider_run, metadata={"gain": np.float64(2.5), "ids": np.arange(3)}
    )
    stored = load_result(path)
    assert_same_samples(stored, slider_run)
    meta = stored.metadata
    assert (meta["scenario"], meta["model_source"], meta["model_sha256"], meta["parameters"]) == (None, None, None, {})
    assert meta["gain"] == 2.5 and meta["ids"] == [0, 1, 2]
    assert stored.tip_frame is None and stored.units["q"] == ["m", "rad"] and stored.units["driving_torques"] == ["N"]
    with pytest.raises(ModelError, match="no tip frame"):
        _ = stored.tip
    with pytest.raises(ModelError, match="unknown frame 'hand'"):
        stored.frame("hand")


def test_csv_header_contract(planar_run, tmp_path):
    """DESIGN §4: '#' lines, then one header row beginning t, q1..qn, tip_x, tip_y, tip_z;
    a plain np.loadtxt reads the table."""
    scenario, result = planar_run
    path = save_result(tmp_path / "run.csv", result, scenario)
    lines = path.read_text(encoding="utf-8").splitlines()
    n_comments = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    assert lines[0].startswith("# rfemb_result: ") and any(
        line.startswith("# parameters: ") for line in lines[:n_comments]
    )
    header = lines[n_comments].split(",")
    contract = ["t"] + [f"q{i}" for i in range(1, 14)] + ["tip_x", "tip_y", "tip_z"]
    extra = [f"qd{i}" for i in range(1, 14)] + [f"qdd{i}" for i in range(1, 14)] + ["tau1", "tau2", "tau3"]
    assert header == contract + extra
    table = np.loadtxt(path, delimiter=",", comments="#", skiprows=n_comments + 1)
    np.testing.assert_array_equal(table[:, :17], np.column_stack([result.t, result.q, result.frames["tip"]]))


def test_csv_other_frames_and_bad_names(slider_run, tmp_path):
    """Frames other than the tip get `<name>_x.._z` columns; a name with ',' cannot be a column."""
    with pytest.raises(ModelError, match=r"'a,b_x'.*\.npz/\.h5"):
        save_result(tmp_path / "slider.csv", slider_run)
    assert list(tmp_path.iterdir()) == []
    b = TreeBuilder()
    arm = b.revolute("arm", parent=None, axis="z", stiffness=10.0)
    hand = b.revolute("hand", parent=arm, axis="z", origin=(0.2, 0.0, 0.0))
    b.add_mass(arm, mass=1.0, com=(0.1, 0.0, 0.0))
    b.add_mass(hand, mass=1.0, com=(0.1, 0.0, 0.0))
    b.add_frame("elbow", arm, (0.2, 0.0, 0.0))
    b.add_frame("tip", hand, (0.2, 0.0, 0.0))
    result = simulate(b.compile(), {hand: Locked(0.3)}, 0.01)  # the second joint driven: "tau2"
    path = save_result(tmp_path / "arm.csv", result)
    header = next(line for line in path.read_text().splitlines() if not line.startswith("#"))
    assert header == "t,q1,q2,tip_x,tip_y,tip_z,qd1,qd2,qdd1,qdd2,tau2,elbow_x,elbow_y,elbow_z"
    assert_same_samples(load_result(path), result)


# ------------------------------------------------------------------ atomic writes


def crashing(writer):
    """`writer`, followed by a crash before the file is complete."""

    def write(tmp, *args):
        writer(tmp, *args)
        assert tmp.stat().st_size > 0  # the temporary file holds the data when the crash comes
        raise RuntimeError("crash while writing")

    return write


@pytest.mark.parametrize("suffix", SUFFIXES)
@pytest.mark.parametrize("existing", [None, b"previous contents"])
def test_crash_leaves_nothing_half_written(planar_run, tmp_path, monkeypatch, suffix, existing):
    scenario, result = planar_run
    path = tmp_path / f"run{suffix}"
    if existing is not None:
        path.write_bytes(existing)
    kind = results.FORMATS[suffix]
    monkeypatch.setitem(results._WRITERS, kind, crashing(results._WRITERS[kind]))
    with pytest.raises(RuntimeError, match="crash while writing"):
        save_result(path, result, scenario)
    assert list(tmp_path.iterdir()) == ([path] if existing else [])  # no temporary file left
    if existing:
        assert path.read_bytes() == existing


def test_crash_inside_numpy_writer(planar_run, tmp_path, monkeypatch):
    """A failure in the middle of the table (np.savetxt stops after some bytes)."""
    scenario, result = planar_run
    path = tmp_path / "run.csv"
    path.write_text("old\n")

    def partial(fh, *args, **kwargs):
        fh.write("0,0.1,0.2\n")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savetxt", partial)
    with pytest.raises(OSError, match="No space"):
        save_result(path, result, scenario)
    assert path.read_text() == "old\n" and list(tmp_path.iterdir()) == [path]


def test_atomic_path(tmp_path):
    """Success replaces the file (mode from the umask, like open()); an interrupt removes the temp file."""
    path = tmp_path / "data.bin"
    path.write_bytes(b"old")
    with atomic_path(path) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".bin" and tmp.exists() and tmp != path
        tmp.write_bytes(b"new")
        assert path.read_bytes() == b"old"
    assert path.read_bytes() == b"new" and list(tmp_path.iterdir()) == [path]
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    with pytest.raises(KeyboardInterrupt), atomic_path(path) as tmp:
        tmp.write_bytes(b"never")
        raise KeyboardInterrupt
    assert path.read_bytes() == b"new" and list(tmp_path.iterdir()) == [path]


# ------------------------------------------------------------------ input errors


@pytest.mark.parametrize("name", ["run.txt", "run", "run.h5.bak"])
def test_unsupported_suffix(planar_run, tmp_path, name):
    scenario, result = planar_run
    for call in (lambda: save_result(tmp_path / name, result, scenario), lambda: load_result(tmp_path / name)):
        with pytest.raises(ModelError, match=r"suffix .* expected one of \.csv, \.npz, \.h5, \.hdf5"):
            call()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"result": "not a result"}, "`result` must be a SimulationResult, got str"),
        ({"scenario": "planar"}, "`scenario` must be a Scenario or None"),
        ({"metadata": [("a", 1)]}, "`metadata` must be a dict"),
        ({"metadata": {"status": "mine"}}, "'status' is written by save_result"),
        ({"metadata": {"a: b": 1}}, "without ':'"),
        ({"metadata": {3: 1}}, "metadata key 3"),
        ({"metadata": {"obj": object()}}, "JSON-compatible"),
    ],
)
def test_save_rejects_bad_input(planar_run, tmp_path, kwargs, fragment):
    scenario, result = planar_run
    arguments = {"result": result, "scenario": scenario} | kwargs
    with pytest.raises(ModelError, match=fragment):
        save_result(tmp_path / "run.npz", arguments.pop("result"), **arguments)
    assert list(tmp_path.iterdir()) == []


def test_missing_h5py(planar_run, tmp_path, monkeypatch):
    scenario, result = planar_run
    monkeypatch.setitem(sys.modules, "h5py", None)  # `import h5py` now raises ImportError
    with pytest.raises(ModelError, match=r"install the `hdf5` extra \(pip install 'rfemb\[hdf5\]'\)"):
        save_result(tmp_path / "run.h5", result, scenario)
    assert list(tmp_path.iterdir()) == []


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such result file"):
        load_result(tmp_path / "absent.npz")


@pytest.fixture
def saved(planar_run, tmp_path):
    """path of a valid result file with the given suffix."""
    scenario, result = planar_run
    return lambda suffix: save_result(tmp_path / f"good{suffix}", result, scenario)


def csv_edit(path, old, new, count=1):
    text = path.read_text(encoding="utf-8")
    assert old in text
    path.write_text(text.replace(old, new, count), encoding="utf-8")


def npz_edit(path, **changes):
    with np.load(path) as data:
        entries = dict(data)
    np.savez(path, **{k: v for k, v in (entries | changes).items() if v is not None})


def write(path, content: bytes):
    path.write_bytes(content)


def write_npy(path):
    with open(path, "wb") as fh:  # np.save(path) would append ".npy" to the name
        np.save(fh, np.zeros(3))


@pytest.mark.parametrize(
    "suffix, spoil, fragment",
    [
        (".csv", lambda p: write(p, b"a,b\n1,2\n"), "no '# rfemb_result"),
        (".csv", lambda p: write(p, b"\xff\xfe\x00binary"), "not a UTF-8 text file"),
        (
            ".csv",
            lambda p: csv_edit(p, "# rfemb_version: ", "# rfemb_version "),
            "line 2: expected '# key: JSON value'",
        ),
        (
            ".csv",
            lambda p: csv_edit(p, '# status: "success"', "# status: success"),
            r"line \d+ \(status\) is not valid JSON",
        ),
        (".csv", lambda p: csv_edit(p, "tip_x,", "x,"), "header .* does not match its layout"),
        (".csv", lambda p: csv_edit(p, '"format_version": 1', '"format_version": 9'), "format version 9"),
        (".csv", lambda p: csv_edit(p, '"tip_frame": "tip"', '"tip_frame": "hand"'), "inconsistent rfemb_result"),
        (".csv", lambda p: csv_edit(p, "\n0,", "\n0,zero,"), "rows must hold 46 numbers"),
        (".csv", lambda p: write(p, b"# rfemb_result: {}\n"), "no header row"),
        (".npz", lambda p: write(p, b"plain text, not an archive"), "not an NPZ archive"),
        (".npz", write_npy, "not an NPZ archive"),
        (".npz", lambda p: np.savez(p, x=np.zeros(3)), "expected text entries 'rfemb_result' and 'metadata'"),
        (".npz", lambda p: npz_edit(p, qd=None), "missing arrays qd"),
        (".npz", lambda p: npz_edit(p, q=np.zeros((4, 13))), r"'q' is float64\(4, 13\); expected float64\(\d+, 13\)"),
        (".npz", lambda p: npz_edit(p, t=np.arange(5)), r"'t' is int64\(5,\)"),
        (".npz", lambda p: npz_edit(p, metadata=np.array("[1, 2]")), "metadata must be a JSON object"),
        (".h5", lambda p: write(p, b"plain text"), "not an HDF5 file"),
        (".h5", lambda p: h5py.File(p, "w").close(), "expected text attributes 'rfemb_result' and 'metadata'"),
    ],
)
def test_load_rejects_foreign_or_damaged_files(saved, suffix, spoil, fragment):
    path = saved(suffix)
    spoil(path)
    with pytest.raises(ModelError, match=fragment) as err:
        load_result(path)
    assert str(path) in str(err.value)


def test_load_rejects_hdf5_without_arrays(saved):
    path = saved(".h5")
    with h5py.File(path, "a") as f:
        del f["frames"]
    with pytest.raises(ModelError, match="missing arrays frames"):
        load_result(path)


# ------------------------------------------------------------------ rfemb simulate --out

SHORT_RUN = ["simulate", "planar", "--braking", "0.1", "--t-end", "1.2", "--json"]
"""~1 s: stop at 1.05 s, end ≥ stop + 0.05 s + one first-mode period (0.08 s)."""


@pytest.mark.parametrize("suffix", [".csv", ".npz", ".h5"])
def test_cli_out(tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        assert main([*SHORT_RUN, "--out", str(path)]) == 0
    summary = json.loads(stdout.getvalue())
    stored = load_result(path)
    assert stored.t[0] == 0.0 and stored.t[-1] == 1.2 and stored.q.shape == (stored.t.size, 13)
    # the run's last pose is the printed final tip position (both the same float64 values)
    assert stored.tip[-1].tolist() == summary["tip_final_m"]
    meta = stored.metadata
    assert meta["scenario"] == "planar" and meta["parameters"]["braking_time"] == 0.1 and meta["status"] == "success"
    assert meta["summary"]["residual_tip_range_mm"] == summary["residual_tip_range_mm"]
    assert list(tmp_path.iterdir()) == [path]


@pytest.mark.parametrize(
    "name, fragment", [("run.txt", "--out: unsupported result file suffix '.txt'"), ("run", "suffix '(none)'")]
)
def test_cli_bad_suffix_fails_before_simulating(tmp_path, monkeypatch, capsys, name, fragment):
    monkeypatch.setattr(Scenario, "simulate", lambda *a, **k: pytest.fail("simulated despite a bad --out"))
    assert_one_line_error([*SHORT_RUN, "--out", str(tmp_path / name)], fragment, capsys)
    assert list(tmp_path.iterdir()) == []


def test_cli_hdf5_without_h5py(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(Scenario, "simulate", lambda *a, **k: pytest.fail("simulated despite a missing h5py"))
    monkeypatch.setitem(sys.modules, "h5py", None)
    assert_one_line_error([*SHORT_RUN, "--out", str(tmp_path / "run.h5")], "rfemb[hdf5]", capsys)


# -- any damaged file: ModelError, never another exception ------------------------------------


def damaged(raw: bytes, seed: int) -> bytes:
    """`raw` with random bytes overwritten, a random cut or random bytes inserted (seeded)."""
    rng = np.random.default_rng(seed)
    b = bytearray(raw)
    kind = seed % 3
    if kind == 0:
        for at in rng.integers(0, len(b), rng.integers(1, 20)):
            b[at] = int(rng.integers(256))
    elif kind == 1:
        b = b[: int(rng.integers(len(b)))]
    else:
        at = int(rng.integers(len(b)))
        b[at:at] = rng.integers(0, 256, int(rng.integers(1, 50))).astype(np.uint8).tobytes()
    return bytes(b)


@pytest.mark.parametrize("suffix", [".csv", ".npz", ".h5"])
@pytest.mark.parametrize("seed", range(8))
def test_damaged_files_raise_model_error(saved, tmp_path, suffix, seed):
    """Found by mutation: a damaged NPZ entry raised BadZipFile (bad CRC-32, bad header)."""
    raw = saved(suffix).read_bytes() if seed else b""
    path = tmp_path / f"damaged{suffix}"
    path.write_bytes(damaged(raw, seed) if raw else raw)
    try:
        load_result(path)
    except ModelError as err:
        assert "\n" not in str(err)


def test_deeply_nested_json_metadata(saved):
    """Found by mutation: RecursionError from json.loads of a deep `# key: [[[...` line."""
    path = saved(".csv")
    csv_edit(path, '"joint_names": ', '"joint_names": ' + "[" * 100_000 + "]" * 100_000 + ', "x": ')
    with pytest.raises(ModelError, match="is not valid JSON"):
        load_result(path)
