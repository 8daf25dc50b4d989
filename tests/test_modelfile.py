"""Model files: the shipped scenarios equal the factories, every form of beam and damping
works, and every documented bad input gives one ModelFileError naming file and key."""

from __future__ import annotations

import copy
import math
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import assert_one_line_error
from rfemb._errors import ModelError, ModelFileError
from rfemb.analysis import natural_modes
from rfemb.dynamics import PartitionedSystem, linearize
from rfemb.io import load_scenario, shipped_models
from rfemb.io._modelfile import SHIPPED_DIR
from rfemb.paper import planar, spatial

ARRAYS = ("parent", "kind", "axis", "origin", "mass", "com", "inertia", "stiffness", "damping", "rest", "gravity")
TIMING = (
    "braking_time",
    "damping",
    "t_brake",
    "t_stop",
    "t_end",
    "vertical",
    "residual_joints",
    "tip_frame",
    "gripper_joint",
    "equivalent_time",
    "rfe",
)


def assert_same_model(a, b, rtol=0.0):
    assert a.names == b.names
    for key in ARRAYS:
        np.testing.assert_allclose(getattr(a, key), getattr(b, key), rtol=rtol, atol=0.0, err_msg=key)
    assert {k: (i, p.tolist()) for k, (i, p) in a.frames.items()} == {
        k: (i, p.tolist()) for k, (i, p) in b.frames.items()
    }


@pytest.mark.parametrize("name, factory", [("planar", planar), ("spatial", spatial)])
def test_shipped_file_is_the_paper_scenario_exactly(name, factory):
    """The shipped files hold the printed data digit for digit: the same floats as the
    factories (zero difference, not a tolerance), the same drives and timing."""
    loaded, built = load_scenario(name), factory()
    assert_same_model(loaded.model, built.model)
    assert loaded.drives == built.drives
    for key in TIMING:
        assert getattr(loaded, key) == getattr(built, key), key
    assert loaded.source == name and len(loaded.source_sha256) == 64
    assert loaded.parameters["model"]["name"] == name


def test_overrides_and_with_braking_agree():
    """braking.time and beams[*].damping overrides equal the factory's arguments."""
    loaded = load_scenario("planar", {"braking.time": 0.47, "beams[*].damping": {"per_sde": 5.0}})
    built = planar(0.47, 5.0)
    assert_same_model(loaded.model, built.model)
    assert loaded.drives == built.drives and loaded.t_end == built.t_end
    again = load_scenario("planar").with_braking(0.47)
    assert again.drives == planar(0.47).drives and again.t_end == planar(0.47).t_end


def write(tmp_path, document: dict | str, name="model.toml"):
    path = tmp_path / name
    path.write_text(document if isinstance(document, str) else to_toml(document))
    return path


def to_toml(value, prefix="") -> str:
    """A minimal TOML writer for the test documents (tables, arrays of tables, values)."""
    lines, tables = [], []
    for key, v in value.items():
        if isinstance(v, dict):
            tables.append((key, v, False))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            tables.append((key, v, True))
        else:
            lines.append(f"{_key(key)} = {_value(v)}")
    out = "\n".join(lines) + "\n"
    for key, v, many in tables:
        full = f"{prefix}{_key(key)}"
        for item in v if many else [v]:
            out += f"\n[[{full}]]\n" if many else f"\n[{full}]\n"
            out += to_toml(item, full + ".")
    return out


def _key(key: str) -> str:
    return key if key.replace("_", "").isalnum() else f'"{key}"'


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def planar_document() -> dict:
    return tomllib.loads((SHIPPED_DIR / "planar.toml").read_text())


def physics_document(sections=10, damping=None) -> dict:
    """The planar robot with the beam of rfemb.analysis._scenario.PLANAR_BEAM from physics."""
    doc = planar_document()
    d = 0.02
    beam = doc["beams"][0]
    del beam["elements"]
    beam.update(
        sections=sections,
        E=1586.5 / (math.pi * d**4 / 64.0),
        density=3.15 / (math.pi * d**2 / 4.0),
        diameter=d,
        G=1586.5 / (math.pi * d**4 / 64.0) / 2.6,
        damping=damping or {"per_sde": sections / 10.0},
    )
    return doc


def test_toml_writer_round_trips_the_shipped_file():
    doc = planar_document()
    assert tomllib.loads(to_toml(doc)) == doc


@pytest.mark.parametrize("sections", [5, 10, 20])
def test_beam_from_physics_matches_the_factory(tmp_path, sections):
    """A physics beam in a file equals planar(sections=m) (its c scaled by m/10) to round-off."""
    loaded = load_scenario(write(tmp_path, physics_document(sections)))
    assert_same_model(loaded.model, planar(sections=sections).model, rtol=1e-14)


def test_classical_rfe_from_a_file(tmp_path):
    doc = physics_document()
    doc["beams"][0]["rfe"] = "classical"
    del doc["outputs"]["residual_joints"]  # default: SDE 1's bending in the plane
    loaded = load_scenario(write(tmp_path, doc))
    built = planar(rfe="classical")
    assert loaded.model.n == built.model.n == 63
    assert_same_model(loaded.model, built.model, rtol=1e-13)
    assert loaded.residual_joints == built.residual_joints and loaded.rfe == "classical"


def first_ratio(scenario) -> float:
    return float(
        natural_modes(linearize(PartitionedSystem(scenario.model, scenario.drives), scenario.t_stop)).damping_ratios[0]
    )


def test_material_damping_does_not_change_with_the_mesh(tmp_path):
    """Kelvin-Voigt η: c_SDE = η·I/Δ, so ζ₁ stays put when the mesh is refined (measured:
    < 0.3 % from 10 to 40 sections, the frequency's own discretisation change), whereas a
    fixed c per SDE makes ζ₁ four times smaller."""
    eta = 2.0e7  # Pa·s: τ = η/E ≈ 1e-4 s
    ratios = [
        first_ratio(load_scenario(write(tmp_path, physics_document(m, {"material": eta}), f"m{m}.toml")))
        for m in (10, 40)
    ]
    assert ratios[1] == pytest.approx(ratios[0], rel=3e-3)
    fixed = [
        first_ratio(load_scenario(write(tmp_path, physics_document(m, {"per_sde": 1.0}), f"c{m}.toml")))
        for m in (10, 40)
    ]
    assert fixed[0] / fixed[1] > 3.5  # SDEs in series: four times as many, each rotates a quarter


def test_loss_time_is_stiffness_proportional(tmp_path):
    scenario = load_scenario(write(tmp_path, physics_document(10, {"loss_time": 1e-4})))
    sde = scenario.model.stiffness > 0
    np.testing.assert_allclose(scenario.model.damping[sde], 1e-4 * scenario.model.stiffness[sde], rtol=1e-15)


def test_first_mode_ratio_is_met(tmp_path):
    """The loss time is solved (Brent) so that ζ₁ at the final pose equals the target."""
    scenario = load_scenario(write(tmp_path, physics_document(10, {"first_mode_ratio": 0.02})))
    assert first_ratio(scenario) == pytest.approx(0.02, rel=1e-9)


def test_units_stiffness_scale_and_tip_mass(tmp_path):
    doc = physics_document()
    doc["beams"][0].update(length="100 cm", diameter="20 mm", stiffness_scale=1.1, tip_mass="50 g")
    scaled = load_scenario(write(tmp_path, doc))
    base = load_scenario(write(tmp_path, physics_document(), "base.toml"))
    sde = base.model.stiffness > 0
    np.testing.assert_allclose(scaled.model.stiffness[sde], 1.1 * base.model.stiffness[sde], rtol=1e-15)
    np.testing.assert_allclose(scaled.model.damping, base.model.damping, rtol=1e-15)
    assert scaled.model.mass.sum() == pytest.approx(base.model.mass.sum() + 0.05, rel=1e-14)


def test_piecewise_drive_types(tmp_path):
    """polynomial and tabulated drives reproduce their data (ascending powers per piece)."""
    pytest.importorskip("rfemb.model._drives").Piecewise  # noqa: B018 - the drive type must exist
    doc = planar_document()
    del doc["braking"]
    doc["drives"] = [
        {
            "joint": "joint1",
            "type": "polynomial",
            "breaks": [0.0, 1.0, 2.0],
            "coefficients": [[0.0, 0.0, 0.5], [0.5, 1.0, -0.5]],
        },  # q = t²/2, then 0.5 + (t-1) - (t-1)²/2
        {"joint": "joint2", "type": "tabulated", "t": [0.0, 0.5, 1.0, 1.5], "q": [0.0, 0.1, 0.3, 0.4]},
        {"joint": "joint3", "type": "locked", "value": "10 deg"},
    ]
    scenario = load_scenario(write(tmp_path, doc))
    j1, j2, j3 = (scenario.model.names.index(f"joint{i}") for i in (1, 2, 3))
    assert scenario.drives[j1](0.5)[0] == pytest.approx(0.125, abs=1e-15)
    assert scenario.drives[j1](1.5)[:2] == pytest.approx((0.5 + 0.5 - 0.125, 0.5), abs=1e-15)
    assert scenario.drives[j1](3.0) == pytest.approx((1.0, 0.0, 0.0), abs=1e-15)
    assert scenario.drives[j2](1.0)[0] == pytest.approx(0.3, abs=1e-15)
    assert scenario.drives[j3](0.0)[0] == pytest.approx(math.radians(10), abs=1e-15)
    assert scenario.braking_time is None and scenario.t_stop == 2.0


def mutate(doc, path, value=None, delete=False):
    node = doc
    for token in path[:-1]:
        node = node[token]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


BAD = [
    # (what, path, value or DELETE, expected key path, expected text)
    ("missing key", ["joints", 0, "name"], "DELETE", "joints[0].name", "missing"),
    ("unknown key", ["beams", 0, "lenght"], 1.0, "beams[0].lenght", "did you mean 'length'"),
    ("wrong type", ["joints", 0, "mass"], "heavy", "joints[0].mass", "expected a mass"),
    ("wrong unit", ["beams", 0, "length"], "1 kg", "beams[0].length", "expected a length"),
    ("not finite", ["joints", 1, "mass"], math.nan, "joints[1].mass", "finite"),
    ("zero mass", ["joints", 0, "mass"], 0.0, "joints[0].mass", "> 0"),
    ("negative mass", ["joints", 1, "mass"], -1.0, "joints[1].mass", "> 0"),
    (
        "inertia not symmetric",
        ["joints", 0, "inertia"],
        [[1e-3, 1e-4, 0.0], [0.0, 1e-3, 0.0], [0.0, 0.0, 1e-3]],
        "joints[0].inertia",
        "symmetric",
    ),
    (
        "inertia not positive semi-definite",
        ["joints", 0, "inertia"],
        [1e-3, 1e-3, -1e-4],
        "joints[0].inertia",
        "positive semi-definite",
    ),
    ("triangle inequality", ["joints", 0, "inertia"], [1e-3, 1e-3, 3e-3], "joints[0].inertia", "triangle"),
    ("zero-length axis", ["joints", 1, "axis"], [0.0, 0.0, 0.0], "joints[1].axis", "zero-length"),
    ("unknown parent", ["joints", 1, "parent"], "joint_1", "joints[1].parent", "did you mean 'joint1'"),
    ("cyclic parents", ["joints", 0, "parent"], "joint3", "joints[0].parent", "cyclic"),
    ("sections < 1", ["beams", 0, "elements", "sde_positions"], [], "beams[0].elements.sde_positions", "at least 1"),
    ("beam length ≤ 0", ["beams", 0, "length"], 0.0, "beams[0].length", "> 0"),
    ("drive on an unknown joint", ["drives", 0, "joint"], "joint7", "drives[0].joint", "unknown joint"),
    ("braking length ≤ 0", ["braking", "time"], -0.1, "braking.time", "> 0"),
    ("braking too long", ["braking", "time"], 2.5, "braking.time", "longer than the motion allows"),
    (
        "output on an unknown body",
        ["outputs", "residual_joints"],
        ["beam.sde11"],
        "outputs.residual_joints",
        "unknown joint",
    ),
    ("unknown tip frame", ["outputs", "tip_frame"], "tips", "outputs.tip_frame", "did you mean 'tip'"),
    ("unknown drive type", ["drives", 2, "type"], "brake", "drives[2].type", "did you mean 'braking'"),
    ("future format", ["format"], 2, "format", "expected 1"),
    ("unknown method", ["simulation", "method"], "euler", "simulation.method", "expected one of"),
    ("drive on a beam SDE", ["drives", 0, "joint"], "beam.sde3", "drives[0].joint", "beam SDE"),
    ("two drives on one joint", ["drives", 1, "joint"], "joint1", "drives[1].joint", "second drive"),
    ("unit of another joint type", ["drives", 0, "speed"], "1 mm/s", "drives[0].speed", "angular speed"),
    ("settle too long", ["simulation", "settle"], 1e6, "simulation.settle", "≤ 100"),
    ("a number beyond floats", ["joints", 0, "mass"], 10**400, "joints[0].mass", "too large"),
]

PHYSICS_BAD = [
    ("sections < 1", "sections", 0, "beams[0].sections", "from 1 to"),
    ("sections too many", "sections", 10**7, "beams[0].sections", "from 1 to 1000"),
    ("a huge integer", "sections", 10**400, "beams[0].sections", "magnitude"),
    ("E ≤ 0", "E", 0.0, "beams[0].E", "> 0"),
    ("density ≤ 0", "density", -7800.0, "beams[0].density", "> 0"),
    ("diameter ≤ 0", "diameter", 0.0, "beams[0].diameter", "> 0"),
    ("sections not an integer", "sections", 2.5, "beams[0].sections", "integer"),
]


@pytest.mark.parametrize("what, path, value, key, text", BAD, ids=[b[0] for b in BAD])
def test_bad_input_names_file_and_key(tmp_path, what, path, value, key, text):
    doc = (
        mutate(planar_document(), path, delete=value == "DELETE")
        if value == "DELETE"
        else mutate(planar_document(), path, value)
    )
    file = write(tmp_path, doc)
    with pytest.raises(ModelFileError) as info:
        load_scenario(file)
    err = info.value
    assert err.file == str(file) and err.key == key, str(err)
    assert text in str(err) and "\n" not in str(err)
    assert str(err).startswith(f"{file}: {key}: ")


@pytest.mark.parametrize("what, key, value, path, text", PHYSICS_BAD, ids=[b[0] for b in PHYSICS_BAD])
def test_bad_physics_beam(tmp_path, what, key, value, path, text):
    doc = physics_document()
    doc["beams"][0][key] = value
    with pytest.raises(ModelFileError, match=text) as info:
        load_scenario(write(tmp_path, doc))
    assert info.value.key == path


def test_bad_files_and_sources(tmp_path):
    with pytest.raises(ModelError, match="unknown model 'plana'"):
        load_scenario("plana")
    with pytest.raises(ModelError, match="does not exist"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ModelFileError, match="invalid TOML"):
        load_scenario(write(tmp_path, "name = \n"))
    with pytest.raises(ModelFileError, match="index out of range"):
        load_scenario("planar", {"beams[3].length": 1.0})
    with pytest.raises(ModelFileError, match="malformed key path"):
        load_scenario("planar", {"beams[0]..length": 1.0})
    assert set(shipped_models()) >= {"planar", "spatial"}


def test_cli_accepts_model_files(tmp_path, capsys):
    """simulate, modes, sweep and optimize take a file; a bad file gives one line, exit 2."""
    from rfemb.cli import main

    file = write(tmp_path, physics_document())
    for argv in (
        ["simulate", str(file), "--json"],
        ["modes", str(file), "--json"],
        ["sweep", str(file), "--from", "0.46", "--to", "0.48", "--num", "3", "--json"],
        ["optimize", str(file), "--range", "0.46", "0.49", "--json"],
    ):
        assert main(argv) == 0, (argv, capsys.readouterr().err)
        capsys.readouterr()
    bad = write(tmp_path, mutate(planar_document(), ["joints", 0, "mass"], -1.0), "bad.toml")
    for command in ("simulate", "modes", "optimize", "sweep"):
        extra = ["--from", "0.4", "--to", "0.5", "--num", "3"] if command == "sweep" else []
        assert_one_line_error([command, str(bad)] + extra, "joints[0].mass", capsys)


# -- property-based: random and mutated files raise only the documented error ------------------


def _paths(node, prefix=()):
    """Every key path of a document (tables and array entries included)."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in items:
        yield prefix + (key,)
        yield from _paths(value, prefix + (key,))


DOCUMENTS = {
    "planar": planar_document(),
    "physics": physics_document(10, {"first_mode_ratio": 0.01}),
    "gantry": tomllib.loads((SHIPPED_DIR / "gantry.toml").read_text()),
}
KEY_POOL = sorted(
    {str(k) for doc in DOCUMENTS.values() for path in _paths(doc) for k in path if isinstance(k, str)}
    | {"lenght", "mass_", "*", ""}
)
toml_values = st.recursive(
    st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-(10**30), 10**30),
        st.just(10**400),
        st.booleans(),
        st.text(max_size=12),
        st.sampled_from(["1 m", "20 mm", "3 kg", "45 deg", "1 mm/s", "x", "-z", "base", "joint2", "tool0"]),
    ),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.sampled_from(KEY_POOL), children, max_size=3),
    max_leaves=8,
)


def mutated(draw, doc):
    """`doc` after 1-3 random edits: replace or delete an existing key, or insert a key
    (valid names in the wrong place, misspellings) into a random table."""
    doc = copy.deepcopy(doc)
    paths = list(_paths(doc))
    for _ in range(draw(st.integers(1, 3))):
        path = list(draw(st.sampled_from(paths)))
        op = draw(st.sampled_from(["replace", "delete", "insert"]))
        try:
            if op == "insert":
                node = doc
                for token in path:
                    node = node[token]
                target = node if isinstance(node, dict) else doc
                target[draw(st.sampled_from(KEY_POOL))] = draw(toml_values)
            else:
                mutate(doc, path, None if op == "delete" else draw(toml_values), delete=op == "delete")
        except (KeyError, IndexError, TypeError):
            continue  # the path vanished with an earlier edit
    return doc


@pytest.mark.slow
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data(), name=st.sampled_from(sorted(DOCUMENTS)))
def test_mutated_files_raise_only_model_file_errors(tmp_path, data, name):
    """Edit random keys of a shipped or physics file (the URDF robot and the first-mode
    ratio solve included): loading either succeeds or raises ModelFileError, one line
    naming the file -- never another exception type."""
    try:
        load_scenario(write(tmp_path, mutated(data.draw, DOCUMENTS[name])))
    except ModelFileError as err:
        assert str(err).startswith(str(tmp_path)) and "\n" not in str(err)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=200))
def test_random_text_raises_only_model_file_errors(tmp_path, text):
    path = tmp_path / "random.toml"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    with pytest.raises(ModelFileError):
        load_scenario(path)


@pytest.mark.slow
def test_a_new_user_copies_the_example_and_changes_beam_and_robot(tmp_path, capsys):
    """A new user's first session: copy the shipped example, change the beam length and the robot
    (another URDF, the beam on another link), and run simulate, modes and optimize."""
    from rfemb.cli import main
    from rfemb.io import shipped_robot

    assert main(["check", "gantry", "--show"]) == 0
    text = capsys.readouterr().out
    robot = tmp_path / "my_robot.urdf"
    robot.write_text(shipped_robot("gantry_arm").read_text().replace('<mass value="4.5"/>', '<mass value="6.0"/>'))
    mine = tmp_path / "my_model.toml"
    mine.write_text(
        text.replace('length = "1.2 m"', 'length = "0.9 m"').replace(
            'urdf = "rfemb:robots/gantry_arm.urdf"', 'urdf = "my_robot.urdf"'
        )
    )
    for argv in (
        ["simulate", str(mine), "--json"],
        ["modes", str(mine), "--json"],
        ["optimize", str(mine), "--json"],
        ["check", str(mine), "--json"],
    ):
        assert main(argv) == 0, capsys.readouterr().err
    outputs = [line for line in capsys.readouterr().out.splitlines() if line.startswith("{")]
    import json

    simulated, modes, optimum, summary = map(json.loads, outputs)
    shipped = load_scenario("gantry")
    assert summary["model_sha256"] == simulated["model_sha256"] != shipped.source_sha256  # the URDF is hashed too
    assert summary["n_coordinates"] == shipped.model.n
    assert summary["total_mass_kg"] == pytest.approx(
        shipped.model.mass.sum() + 1.5 - 0.3 * 7850 * math.pi * 1e-4, rel=1e-12
    )
    assert (
        modes["frequencies_hz"][0]
        > 1.5
        * natural_modes(linearize(PartitionedSystem(shipped.model, shipped.drives), shipped.t_stop)).frequencies_hz[0]
    )
    assert optimum["residual_tip_range_mm"] <= optimum["baseline_residual_tip_range_mm"]


def test_urdf_errors_name_the_model_file_key(tmp_path):
    doc = tomllib.loads((SHIPPED_DIR / "gantry.toml").read_text())
    doc["robot"]["urdf"] = "missing.urdf"
    with pytest.raises(ModelFileError, match="robot.urdf: cannot read 'missing.urdf'"):
        load_scenario(write(tmp_path, doc))
    (tmp_path / "broken.urdf").write_text("<robot name='x'><link name='a'/><joint/></robot>")
    doc["robot"]["urdf"] = "broken.urdf"
    with pytest.raises(ModelFileError) as info:
        load_scenario(write(tmp_path, doc))
    assert info.value.key == "robot.urdf" and "broken.urdf" in str(info.value)
    doc = tomllib.loads((SHIPPED_DIR / "gantry.toml").read_text())
    doc["beams"][0]["parent"] = "tool_0"
    with pytest.raises(ModelFileError, match="did you mean 'tool0'"):
        load_scenario(write(tmp_path, doc))


def test_masses_and_frames_on_a_urdf_link_are_in_the_link_frame(tmp_path):
    """A payload and a frame given in tool0's frame land at tool0 + R·position (R: tool0's
    rotation at q = 0, from the URDF)."""
    from rfemb.dynamics import frame_position
    from rfemb.io import add_urdf, shipped_robot
    from rfemb.model import TreeBuilder

    doc = tomllib.loads((SHIPPED_DIR / "gantry.toml").read_text())
    offset = [0.0, 0.0, 0.05]
    doc["masses"] = [{"body": "tool0", "mass": 0.5, "com": offset, "inertia": [1e-3, 2e-3, 2.5e-3]}]
    doc["frames"] = [{"name": "payload", "body": "tool0", "position": offset}]
    loaded, bare = load_scenario(write(tmp_path, doc)).model, load_scenario("gantry").model
    rotation = add_urdf(TreeBuilder(), shipped_robot("gantry_arm")).placement("tool0").rotation
    q0 = np.zeros(loaded.n)
    expected = frame_position(bare, q0, "tool0") + rotation @ offset
    np.testing.assert_allclose(frame_position(loaded, q0, "payload"), expected, atol=1e-15)
    assert loaded.mass.sum() == pytest.approx(bare.mass.sum() + 0.5, rel=1e-15)


def test_defaults_byte_order_mark_and_empty_overrides(tmp_path):
    doc = planar_document()
    doc["gravity"] = [0.0, 9.81, 0.0]  # gravity along +y: y is still the vertical axis
    del doc["outputs"]["vertical"]
    assert load_scenario(write(tmp_path, doc)).vertical == 1
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + (SHIPPED_DIR / "planar.toml").read_bytes())
    assert load_scenario(bom).model.n == 13
    with pytest.raises(ModelFileError, match="no entries here"):
        load_scenario("planar", {"masses[*].mass": 1.0})


def test_first_mode_ratio_that_cannot_be_met(tmp_path):
    """No drives and no gravity leave the robot free: its first mode is a rigid one."""
    doc = physics_document(10, {"first_mode_ratio": 0.02})
    for key in ("braking", "drives"):
        del doc[key]
    doc["gravity"] = [0.0, 0.0, 0.0]
    with pytest.raises(ModelFileError) as info:
        load_scenario(write(tmp_path, doc))
    assert info.value.key == "beams[0].damping.first_mode_ratio"


def test_the_reference_page_example_loads_and_simulates(tmp_path):
    """docs/model-format.md's example is a valid model (the page cannot rot unnoticed)."""
    import pathlib
    import re

    page = (pathlib.Path(__file__).parents[1] / "docs" / "model-format.md").read_text()
    example = re.findall(r"```toml\n(.*?)```", page, re.S)[-1]
    scenario = load_scenario(write(tmp_path, example))
    assert scenario.name == "pendulum-rod" and scenario.model.n == 9
    assert first_ratio(scenario) == pytest.approx(0.01, rel=1e-9)
    result = scenario.simulate()
    assert result.success and result.fallback is None


def test_the_modal_step_rule_tolerance_from_the_model_file():
    """[simulation] step_tol reaches the modal step rule; a tighter one takes more steps."""
    default = load_scenario("planar")
    tight = load_scenario("planar", {"simulation.step_tol": 1e-6})
    assert "step_tol" not in default.solver and tight.solver["step_tol"] == 1e-6
    assert tight.simulate().n_steps > default.simulate().n_steps
    for value in (0, -1.0, "x"):
        with pytest.raises(ModelFileError, match="step_tol"):
            load_scenario("planar", {"simulation.step_tol": value})


def test_modal_radaus_energy_step_rule_from_the_model_file():
    """[simulation] energy_tol reaches modal-radau's energy step rule and belongs to that method alone (a plan's
    `step_tol` under `--method modal-radau` keeps Radau's fixed steps)."""
    radau = {"simulation.method": "modal-radau"}
    assert load_scenario("planar", radau | {"simulation.energy_tol": 1e-3}).solver["energy_tol"] == 1e-3
    assert "energy_tol" not in load_scenario("planar", radau | {"simulation.step_tol": 1e-6}).solver
    with pytest.raises(ModelFileError, match="energy_tol.*modal-radau"):
        load_scenario("planar", {"simulation.energy_tol": 1e-3})
    with pytest.raises(ModelFileError, match="energy_tol"):
        load_scenario("planar", radau | {"simulation.energy_tol": 0})
