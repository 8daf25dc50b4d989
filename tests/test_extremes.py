"""Extreme physical parameters are right or refused (docs/limits.md, "Extremes").

Over stiffness scale 1e-3 … 1e4, SDE damping 0 … 1e3 N·m·s/rad, 1 … 100 sections, beam
length 0.1 … 5 m, tip mass 0 … 10 kg and braking length 1 ms … 2·T_eq, for the planar and the
spatial robot: a case either fails with a clear error (ModelError: bad input; SimulationError:
one line naming t and the state) or finishes within its budget with finite results, and on a
sampled subset its residual agrees with a tight SciPy Radau reference to 0.1 %.
"""

from __future__ import annotations

import math
import time
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from rfemb._errors import FallbackWarning, ModelError, SimulationError
from rfemb.io import load_scenario
from rfemb.io._modelfile import SHIPPED_DIR

EI, DIAMETER = 1586.5, 0.02
"""N·m², m: the paper's beams (EI = k·Δ of both printed beams; a 20 mm rod)."""
MASS_PER_LENGTH = {"planar": 3.15, "spatial": 2.45355}
"""kg/m, ρA of the printed element data."""
EQUIVALENT_TIME = {"planar": 1.0, "spatial": 2.0}
"""s, T_eq of the shipped files."""
BUDGET_S = 300.0
"""s of wall time one case may take (the machine may be loaded; a 100-section spatial case
takes ~30 s unloaded)."""
RELATIVE, FLOOR = 1e-3, 1e-9
"""Agreement with the reference: 0.1 % of the reference's residual tip range, or 1 nm for a
residual so small that its relative digits are the reference's own tolerance."""


def document(kind: str) -> dict:
    """The shipped planar or spatial file with its beam built from physics (the same EI and ρA)."""
    doc = tomllib.loads((SHIPPED_DIR / f"{kind}.toml").read_text())
    beam = doc["beams"][0]
    del beam["elements"]
    area, inertia = math.pi * DIAMETER**2 / 4, math.pi * DIAMETER**4 / 64
    beam.update(sections=10, E=EI / inertia, density=MASS_PER_LENGTH[kind] / area, diameter=DIAMETER)
    return doc


def overrides_of(case: dict) -> dict:
    """The key-path overrides of one case."""
    return {
        "beams[0].stiffness_scale": case["scale"],
        "beams[0].damping": {"per_sde": case["damping"]},
        "beams[0].sections": case["sections"],
        "beams[0].length": case["length"],
        "beams[0].tip_mass": case["tip_mass"],
        "braking.time": case["braking"],
    }


def write_doc(path, doc: dict) -> Path:
    """`doc` as a TOML file (the shipped files' value types only)."""
    path = Path(path)
    path.write_text(_toml(doc))
    return path


def _toml(table: dict, prefix: str = "") -> str:
    lines, subtables = [], []
    for key, value in table.items():
        if isinstance(value, dict):
            subtables.append((key, value, False))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            subtables.append((key, value, True))
        else:
            lines.append(f"{key} = {_value(value)}")
    text = "\n".join(lines) + "\n"
    for key, value, many in subtables:
        for item in value if many else [value]:
            text += f"\n[[{prefix}{key}]]\n" if many else f"\n[{prefix}{key}]\n"
            text += _toml(item, f"{prefix}{key}.")
    return text


def _value(value) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return '"' + value + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_value(v)}" for k, v in value.items()) + "}"
    return repr(value)


def cases(kind: str, *, most_sections: int = 100):
    """Hypothesis strategy of one case of `kind`."""
    return st.fixed_dictionaries(
        {
            "scale": st.floats(-3, 4).map(lambda e: 10.0**e),
            "damping": st.one_of(st.just(0.0), st.floats(-3, 3).map(lambda e: 10.0**e)),
            "sections": st.integers(1, most_sections),
            "length": st.floats(0.1, 5.0),
            "tip_mass": st.one_of(st.just(0.0), st.floats(0.0, 10.0)),
            "braking": st.floats(1e-3, 2.0 * EQUIVALENT_TIME[kind]),
        }
    )


def run_case(tmp_path, kind: str, case: dict):
    """(scenario, result) of a case, or None when it was refused with a clear error."""
    path = write_doc(tmp_path / f"{kind}.toml", document(kind))
    try:
        scenario = load_scenario(path, overrides_of(case))
    except ModelError as err:
        assert "\n" not in str(err)
        return None
    started = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FallbackWarning)  # recorded in result.fallback
            result = scenario.simulate()
    except SimulationError as err:
        assert " at t = " in str(err) and "\n" not in str(err) and np.isfinite(err.t)
        return None
    assert time.perf_counter() - started < BUDGET_S
    for name in ("t", "q", "qd", "qdd", "driving_torques"):
        assert np.isfinite(getattr(result, name)).all(), name
    vibration = scenario.residual(result)
    assert np.isfinite([vibration.tip_range, *vibration.joint_range.values(), *vibration.tip_final]).all()
    assert all(np.isfinite(p).all() for p in result.frames.values())
    return scenario, result


def assert_matches_reference(scenario, result) -> None:
    """The residual tip range agrees with SciPy's LSODA (stiff or not, as it finds) at rtol 1e-10 to
    0.1 % (or 1 nm), the reference within a 600 s budget."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FallbackWarning)
        reference = scenario.simulate(method="LSODA", rtol=1e-10, atol=1e-12, max_wall=600.0)
    got, want = scenario.residual(result).tip_range, scenario.residual(reference).tip_range
    assert abs(got - want) <= RELATIVE * want + FLOOR, (got, want)


SETTINGS = dict(
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
    derandomize=True,
    phases=[Phase.explicit, Phase.generate],  # no shrinking: a case costs seconds, the failing one is printed
)


@pytest.mark.parametrize("kind", ["planar", "spatial"])
@settings(max_examples=2, **SETTINGS)
@given(data=st.data())
def test_extremes_are_right_or_refused(tmp_path, kind, data):
    """CI's bounded set: two cases per robot, at most 4 sections."""
    run_case(tmp_path, kind, data.draw(cases(kind, most_sections=4)))


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["planar", "spatial"])
@settings(max_examples=5, **SETTINGS)
@given(data=st.data())
def test_extremes_over_the_whole_box(tmp_path, kind, data):
    run_case(tmp_path, kind, data.draw(cases(kind)))


REFERENCE_CASES = [
    # (kind, scale, damping, sections, length, tip mass, braking): drawn from the subset ≤ 6 sections,
    # scale ≤ 100, length ≥ 0.5 m and written out (4 digits). At the modal step rule's default tolerance
    # (1e-5) they agree with the modal method at 1e-9 to 1.3e-7 .. 6.1e-5; the first default, 2e-4, missed
    # the second, fifth and sixth by 0.13-0.4 % (an undamped 1 ms stop, stiff two-section beams).
    ("planar", 1.0, 0.0, 1, 0.5, 0.0, 0.001),
    ("planar", 10.0, 0.0069, 2, 1.239, 0.0, 1.757),
    ("planar", 0.2947, 12.59, 4, 1.456, 6.604, 1.201),
    ("planar", 1.0, 0.9999, 6, 4.169, 0.0, 0.5),
    ("spatial", 1.0, 0.0, 1, 0.5, 0.0, 0.001),
    ("spatial", 10.0, 0.0069, 2, 1.239, 0.0, 3.514),
    ("spatial", 0.2947, 12.59, 4, 1.456, 6.604, 2.402),
    ("spatial", 1.0, 0.9999, 6, 4.169, 0.0, 0.5),
]


def _reference_params():
    for kind, scale, damping, sections, length, tip, braking in REFERENCE_CASES:
        case = dict(scale=scale, damping=damping, sections=sections, length=length, tip_mass=tip, braking=braking)
        yield pytest.param(kind, case, id=f"{kind}-k{scale:g}-c{damping:g}-m{sections}-L{length:g}")


@pytest.mark.slow
@pytest.mark.parametrize("kind, case", list(_reference_params()))
def test_extremes_agree_with_a_tight_reference(tmp_path, kind, case):
    """The sampled subset where a tight reference is affordable (an undamped 1.7 kHz mode of a
    0.1 m stiff beam would cost the reference ~10⁶ steps)."""
    outcome = run_case(tmp_path, kind, case)
    assert outcome is not None
    assert_matches_reference(*outcome)
