"""Every count limit of docs/limits.md, at its value and just past it."""

from __future__ import annotations

import os

import numpy as np
import pytest

from rfemb._errors import ModelError, ModelFileError
from rfemb.io import _modelfile, add_urdf, load_scenario
from rfemb.io._modelfile import MAX_DRIVE_DEGREE, MAX_DRIVE_PIECES, MAX_SECTIONS, SHIPPED_DIR
from rfemb.io._schema import MAX_TABLES, read_toml
from rfemb.io._urdf import MAX_URDF_BYTES
from rfemb.model import TreeBuilder
from test_modelfile import physics_document, planar_document, write


def load(tmp_path, doc):
    return load_scenario(write(tmp_path, doc))


def test_tables_in_an_array_of_tables(tmp_path):
    doc = planar_document()
    doc["frames"] = [{"name": f"f{i}", "body": "joint3"} for i in range(MAX_TABLES)]
    assert len(load(tmp_path, doc).model.frames) >= MAX_TABLES
    doc["frames"].append({"name": "one_more", "body": "joint3"})
    with pytest.raises(ModelFileError, match=f"frames: found {MAX_TABLES + 1} tables; expected at most {MAX_TABLES}"):
        load(tmp_path, doc)


def element_beam(doc, m: int) -> dict:
    """`doc` with its beam replaced by m equal sections of element data (the same 1 m, 3.15 kg rod)."""
    el = doc["beams"][0]["elements"]
    dx = 1.0 / m
    el["sde_positions"] = ((np.arange(m) + 0.5) * dx).tolist()
    el["masses"] = [3.15 * dx / 2] + [3.15 * dx] * (m - 1) + [3.15 * dx / 2]
    el["perpendicular"] = [1e-6] * (m + 1)
    el["axial"] = [0.0] * (m + 1)
    el["stiffness"] = 1586.5 / dx
    doc["outputs"] = {"residual_joints": ["beam.sde1"], "tip_frame": "tip"}
    return doc


@pytest.mark.slow
def test_sections_of_element_data(tmp_path):
    assert load(tmp_path, element_beam(planar_document(), MAX_SECTIONS)).beam.sde_joints.shape == (MAX_SECTIONS, 1)
    with pytest.raises(ModelFileError, match=f"found {MAX_SECTIONS + 1} SDEs; expected at most {MAX_SECTIONS}"):
        load(tmp_path, element_beam(planar_document(), MAX_SECTIONS + 1))


def test_sections_of_element_data_past_the_limit_fail_fast(tmp_path):
    with pytest.raises(ModelFileError, match="beams\\[0\\].elements.sde_positions: found 1001 SDEs"):
        load(tmp_path, element_beam(planar_document(), MAX_SECTIONS + 1))


@pytest.mark.slow
def test_sections_of_a_physics_beam(tmp_path):
    assert load(tmp_path, physics_document(MAX_SECTIONS)).beam.sde_joints.shape == (MAX_SECTIONS, 1)
    with pytest.raises(ModelFileError, match=f"expected an integer from 1 to {MAX_SECTIONS}"):
        load(tmp_path, physics_document(MAX_SECTIONS + 1))


def test_joints_of_the_model(tmp_path, monkeypatch):
    """The planar robot (3 joints) with a 10-section beam: 13 joints; a limit of 13 holds, 12 refuses it."""
    monkeypatch.setattr(_modelfile, "MAX_JOINTS", 13)
    assert load(tmp_path, planar_document()).model.n == 13
    monkeypatch.setattr(_modelfile, "MAX_JOINTS", 12)
    with pytest.raises(ModelFileError, match="beams\\[0\\]: the model reaches 13 joints with this beam"):
        load(tmp_path, planar_document())


def tabulated(pieces: int) -> dict:
    doc = planar_document()
    del doc["braking"]
    t = np.linspace(0.0, 1.0, pieces + 1)
    doc["drives"] = [
        {"joint": "joint1", "type": "tabulated", "t": t.tolist(), "q": (0.1 * t**2).tolist()},
        {"joint": "joint2", "type": "locked"},
        {"joint": "joint3", "type": "locked"},
    ]
    return doc


@pytest.mark.slow
def test_pieces_of_a_tabulated_drive_at_the_limit(tmp_path):
    scenario = load(tmp_path, tabulated(MAX_DRIVE_PIECES))
    assert scenario.drives[0](1.0)[0] == pytest.approx(0.1, abs=1e-12)


def test_pieces_of_a_tabulated_drive_past_the_limit(tmp_path):
    with pytest.raises(ModelFileError, match=f"drives\\[0\\].t: found {MAX_DRIVE_PIECES + 1} pieces"):
        load(tmp_path, tabulated(MAX_DRIVE_PIECES + 1))


def polynomial(degree: int) -> dict:
    doc = tabulated(1)
    coefficients = [0.0] * (degree + 1)
    coefficients[1] = 0.0  # q = 0 everywhere, q' = 0 at both ends: a valid drive of any degree
    doc["drives"][0] = {"joint": "joint1", "type": "polynomial", "breaks": [0.0, 1.0], "coefficients": [coefficients]}
    return doc


def test_degree_of_a_polynomial_drive(tmp_path):
    assert load(tmp_path, polynomial(MAX_DRIVE_DEGREE)).t_stop == 1.0
    with pytest.raises(
        ModelFileError, match=f"expected at most {MAX_DRIVE_DEGREE + 1} \\(degree ≤ {MAX_DRIVE_DEGREE}\\)"
    ):
        load(tmp_path, polynomial(MAX_DRIVE_DEGREE + 1))


def test_pieces_of_a_polynomial_drive(tmp_path):
    doc = tabulated(1)
    breaks = np.linspace(0.0, 1.0, MAX_DRIVE_PIECES + 2)
    doc["drives"][0] = {
        "joint": "joint1",
        "type": "polynomial",
        "breaks": breaks.tolist(),
        "coefficients": [[0.0]] * (breaks.size - 1),
    }
    with pytest.raises(ModelFileError, match=f"drives\\[0\\].breaks: found {MAX_DRIVE_PIECES + 1} pieces"):
        load(tmp_path, doc)


GANTRY = (SHIPPED_DIR / "gantry.toml").read_text()


def test_a_device_is_not_read_to_its_end(tmp_path):
    """/dev/zero as a model file or a URDF: refused after the limit, not read forever."""
    with pytest.raises(ModelError, match="'/dev/zero' is not a regular file"):
        load_scenario("/dev/zero")
    os.mkfifo(tmp_path / "fifo")  # opening it would block until something writes
    for device in ("/dev/zero", "fifo"):
        model = write(tmp_path, GANTRY.replace("rfemb:robots/gantry_arm.urdf", device))
        with pytest.raises(ModelFileError, match=f"robot.urdf: cannot read '{device}' \\(not a regular file\\)"):
            load_scenario(model)
        with pytest.raises(ModelError, match="not a regular file"):
            add_urdf(TreeBuilder(), device if device.startswith("/") else tmp_path / device)
    with pytest.raises(ModelFileError, match="cannot read the file \\(not a regular file\\)"):
        read_toml(tmp_path / "fifo")


def padded(text: str, size: int) -> str:
    """`text` followed by XML comments (lines of at most 1000 bytes) to exactly `size` bytes."""
    missing = size - len(text.encode())
    line = "<!--" + "x" * 992 + "-->\n"  # 1000 bytes
    last = missing % len(line)
    return text + line * (missing // len(line)) + ("<!--" + "x" * (last - 8) + "-->\n" if last else "")


@pytest.mark.slow
def test_urdf_file_size(tmp_path):
    robot = (SHIPPED_DIR / "robots" / "gantry_arm.urdf").read_text()
    model = write(tmp_path, GANTRY.replace("rfemb:robots/gantry_arm.urdf", "robot.urdf"))
    (tmp_path / "robot.urdf").write_text(padded(robot, MAX_URDF_BYTES))
    assert (tmp_path / "robot.urdf").stat().st_size == MAX_URDF_BYTES
    assert load_scenario(model).model.n > 0
    (tmp_path / "robot.urdf").write_text(padded(robot, MAX_URDF_BYTES + 1))
    with pytest.raises(ModelError, match=f"larger than {MAX_URDF_BYTES} bytes"):
        add_urdf(TreeBuilder(), tmp_path / "robot.urdf")
