"""Hostile input (docs/limits.md): deep nesting, free hinges and unstable modes give one
clear answer, never a traceback, a hang or a NaN."""

from __future__ import annotations

import contextlib
import io
import json
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import assert_one_line_error
from rfemb._errors import ModelError, ModelFileError
from rfemb.analysis import natural_modes
from rfemb.cli import main
from rfemb.dynamics import LinearModel
from rfemb.io import load_scenario
from rfemb.io._modelfile import SHIPPED_DIR
from rfemb.io._schema import MAX_DEPTH, MAX_FILE_BYTES
from rfemb.model import beam_from_elements, beam_from_physics
from rfemb.studies import read_spec
from test_modelfile import DOCUMENTS, mutated, to_toml

PLANAR = (SHIPPED_DIR / "planar.toml").read_text()

UPRIGHT = """format = 1
gravity = [0.0, -9.81, 0.0]

[[joints]]
name = "j"
type = "revolute"
axis = "z"
mass = 1.0

[[beams]]
parent = "j"
axis = "y"
bending_axis = "z"
length = 1.0
damping = { per_sde = 0.01 }

[beams.elements]
sde_positions = [0.25, 0.75]
masses = [0.25, 0.5, 0.25]
perpendicular = [1e-4, 1e-4, 1e-4]
axial = [0.0, 0.0, 0.0]
stiffness = 1.0

[[drives]]
joint = "j"
type = "locked"
"""
"""A 1 m beam standing up on a locked joint, its SDEs (1 N·m/rad) too soft to carry it:
gravity's negative stiffness (~ -m·g·l/2 ≈ -2.5 N·m/rad) makes its first mode unstable."""


def write(tmp_path, text: str, name: str = "model.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# -- defect 1: deep nesting ------------------------------------------------------------------


def nested_array(levels: int) -> str:
    return "[" * levels + "]" * levels


@pytest.mark.parametrize(
    "text",
    [
        f"gravity = {nested_array(600)}\n",  # tomllib recurses per level: RecursionError
        f"gravity = {'{a = ' * 600}1{'}' * 600}\n",
        "[" + ".".join(["a"] * 1000) + "]\nx = 1\n",  # parses, but copying it recursed
    ],
    ids=["arrays", "inline tables", "table header"],
)
def test_deep_nesting_is_one_line_and_exit_2(tmp_path, capsys, text):
    """Failed before: RecursionError in tomllib.loads or copy.deepcopy, exit 1, ~3000 lines."""
    assert_one_line_error(["check", str(write(tmp_path, text))], f"more than {MAX_DEPTH} levels", capsys)


def test_nesting_limit_holds_at_and_past_the_limit(tmp_path):
    """MAX_DEPTH levels below the document are read (then refused as an unknown key), one more is not."""
    at = write(tmp_path, f"extra = {nested_array(MAX_DEPTH)}\n" + PLANAR)
    with pytest.raises(ModelFileError, match="extra: unknown key"):
        load_scenario(at)
    past = write(tmp_path, f"extra = {nested_array(MAX_DEPTH + 1)}\n" + PLANAR)
    with pytest.raises(ModelFileError, match=f"more than {MAX_DEPTH} levels"):
        load_scenario(past)


def test_deep_overrides_are_refused(capsys):
    """A --set key path or value nested past the limit: one line, exit 2."""
    deep_key = ".".join(["a"] * (MAX_DEPTH + 2)) + "=1"
    assert_one_line_error(["check", "planar", "--set", deep_key], f"more than {MAX_DEPTH} levels", capsys)
    assert_one_line_error(["check", "planar", "--set", f"a={nested_array(600)}"], "nested too deeply", capsys)
    assert_one_line_error(["check", "planar", "--set", f"a={nested_array(MAX_DEPTH + 1)}"], "levels", capsys)
    with pytest.raises(ModelFileError, match="key path of 201 characters"):
        load_scenario("planar", {"a" * 201: 1})


def test_file_size_limit(tmp_path, capsys):
    """A file of MAX_FILE_BYTES is read; one byte more is refused before parsing."""
    body = PLANAR + "\n"
    at = write(tmp_path, body + "#" * (MAX_FILE_BYTES - len(body.encode()) - 1) + "\n")
    assert at.stat().st_size == MAX_FILE_BYTES
    assert load_scenario(at).name == "planar"
    past = write(tmp_path, body + "#" * (MAX_FILE_BYTES - len(body.encode())) + "\n", "big.toml")
    assert_one_line_error(["check", str(past)], f"larger than {MAX_FILE_BYTES} bytes", capsys)


# -- defect 2: a zero-stiffness SDE is a free hinge, refused everywhere -----------------------


def test_zero_stiffness_element_data_is_refused_by_check(tmp_path, capsys):
    """Failed before: `rfemb check` said valid (exit 0), simulate then exited 1."""
    text = PLANAR.replace("stiffness = 15865.0", "stiffness = 0.0")
    assert_one_line_error(["check", str(write(tmp_path, text))], "beams[0].elements: RFEBeam: SDE 1", capsys)
    assert_one_line_error(
        ["modes", "planar", "--set", "beams[0].elements.stiffness=[1.0, 1.0, 0.0, 1, 1, 1, 1, 1, 1, 1]"],
        "SDE 3 has bending stiffness 0",
        capsys,
    )


def test_zero_stiffness_one_rule_for_element_data_and_physics():
    kwargs = dict(length=1.0, sde_positions=[0.5], masses=[1.0, 1.0], perpendicular=0.0, axial=0.0, damping=0.0)
    with pytest.raises(ModelError, match="free hinge"):
        beam_from_elements(stiffness=0.0, **kwargs)
    with pytest.raises(ModelError, match="free hinge"):
        beam_from_elements(stiffness=[[1.0, 0.0]], **kwargs)  # the second bending axis too
    assert beam_from_elements(stiffness=1e-3, **kwargs).stiffness.min() == 1e-3
    with pytest.raises(ModelError, match="`E`"):
        beam_from_physics(1.0, 2, E=0.0, density=1.0, diameter=0.01)


# -- defect 3: unstable and overdamped modes are labelled, never NaN --------------------------


def linear(K, C) -> LinearModel:
    n = len(K)
    return LinearModel(0.0, np.zeros(n), np.arange(n), np.eye(n), np.diag(C), np.diag(K))


def test_modes_label_unstable_overdamped_and_rigid_without_warnings():
    """Failed before: sqrt of a negative λ1·λ2 (RuntimeWarning, NaN); the overdamped mode's
    ζ was paired with the unstable mode's eigenvalue."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        modes = natural_modes(linear([4.0, 1.0, -2.0, 0.0], [0.1, 5.0, 0.1, 0.3]))
    assert modes.kinds == ("unstable", "rigid", "overdamped", "oscillatory")
    assert np.isfinite(modes.frequencies_hz).all()
    np.testing.assert_allclose(modes.frequencies_hz, np.array([0.0, 0.0, 1.0, 2.0]) / (2 * np.pi), rtol=1e-12)
    # exact: ζ = c/(2√k) for the overdamped (k = 1, c = 5) and oscillatory (k = 4, c = 0.1) modes
    np.testing.assert_allclose(modes.damping_ratios[2:], [2.5, 0.025], rtol=1e-10)
    assert np.isnan(modes.damping_ratios[:2]).all()  # no ratio exists for these two


def test_modes_command_reports_an_unstable_beam(tmp_path, capsys):
    """`rfemb modes --json` of a beam that buckles under its weight: valid JSON, the mode labelled."""
    file = write(tmp_path, UPRIGHT)
    assert main(["modes", str(file), "--json"]) == 0
    data = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"{c} in the JSON"))
    assert data["mode_kinds"] == ["unstable", "oscillatory"]
    assert data["frequencies_hz"][0] == 0.0 and data["damping_ratios"][0] is None and data["periods_s"][0] is None
    assert main(["modes", str(file)]) == 0
    table = capsys.readouterr().out
    assert "unstable" in table and "nan" not in table.lower()


# -- the command line over mutated model files and random specs --------------------------------


def check_status(argv) -> tuple[int, list[str]]:
    """(exit status, stderr lines) of `rfemb argv` run in this process."""
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        status = main(argv)
    return status, [line for line in err.getvalue().splitlines() if not line.startswith("rfemb: warning:")]


def assert_result_or_one_line(argv) -> None:
    status, lines = check_status(argv)
    assert status == 0 and not lines or status == 2 and len(lines) == 1 and lines[0].startswith("rfemb: error:"), (
        status,
        lines[:3],
    )


FUZZ = dict(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture], derandomize=True)


@settings(max_examples=15, **FUZZ)
@given(data=st.data(), name=st.sampled_from(sorted(DOCUMENTS)))
def test_mutated_model_files_through_the_command_line(tmp_path, data, name):
    """`rfemb check` of a mutated file: a result (exit 0) or one line and exit 2, in this process."""
    path = tmp_path / "mutated.toml"
    path.write_text(to_toml(mutated(data.draw, DOCUMENTS[name])))
    assert_result_or_one_line(["check", str(path), "--json"])


@pytest.mark.slow
@settings(max_examples=300, **FUZZ)
@given(data=st.data(), name=st.sampled_from(sorted(DOCUMENTS)))
def test_many_mutated_model_files_through_the_command_line(tmp_path, data, name):
    path = tmp_path / "mutated.toml"
    path.write_text(to_toml(mutated(data.draw, DOCUMENTS[name])))
    assert_result_or_one_line(["check", str(path), "--json"])


@settings(max_examples=40, **FUZZ)
@given(raw=st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_any_bytes_as_a_model_file_or_a_study_spec(tmp_path, raw):
    path = tmp_path / "any.toml"
    path.write_bytes(raw)
    assert_result_or_one_line(["check", str(path)])
    with contextlib.suppress(ModelError):
        read_spec(path)
