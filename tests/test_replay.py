"""Replay of a measured motion on the shipped panda-strip model, the residual metric, and the command.

The fixture is derived from the public panda-strip measurements (Mamedov et al., ICRA 2023,
arXiv 2210.00578, their `beam_handling` repository; tests/data/README.md): the strip
horizontal, a 15 cm motion, then ringing at 2.93 Hz."""

from __future__ import annotations

import dataclasses
import json
import lzma
import warnings
from pathlib import Path

import numpy as np
import pytest

from conftest import assert_one_line_error  # tests/ is on sys.path under pytest
from rfemb._errors import ModelError
from rfemb.cli import main
from rfemb.io import load_scenario, read_robot_log
from rfemb.io._tomlout import toml_text
from rfemb.validation import Measurement, fit_error, fit_measurement, identify, measurement_of, replay, torque_residual

FIXTURE = Path(__file__).parent / "data" / "panda_strip_ocp_Z_15cm_1_every2ms.csv.xz"


@pytest.mark.slow  # two models built, one from its URDF
def test_the_shipped_joints_are_the_setup_descriptions_urdf(tmp_path):
    """panda-strip.toml writes the URDF's joints out (no URDF reader needed); the URDF builds the same tree."""
    pytest.importorskip("yourdfpy")
    shipped = load_scenario("panda-strip")
    document = dict(shipped.parameters["model"])
    joints = [j for j in document["joints"] if j["name"] == "clamp"]
    document["joints"] = [joints[0] | {"parent": "beam", "origin": [0.0, 0.0, 0.0], "axis": "y"}]
    document["robot"] = {"urdf": "rfemb:robots/panda_strip.urdf"}
    path = tmp_path / "urdf.toml"
    path.write_text(toml_text(document))
    a, b = shipped.model, load_scenario(path).model
    assert a.names == b.names
    for key in ("parent", "axis", "origin", "mass", "com", "inertia"):
        np.testing.assert_allclose(getattr(a, key), getattr(b, key), rtol=1e-12, atol=1e-15, err_msg=key)


@pytest.mark.slow  # scipy.signal's import alone takes seconds
def test_the_metric_of_a_known_signal():
    t = np.arange(0.0, 8.0, 1e-3)
    tau = np.zeros((t.size, 3))
    tau[:, 1] = 2.0 + 0.3 * np.sin(2 * np.pi * 3.0 * t)  # offset removed, 3 Hz passes the 1.5-6 Hz band
    tau[:, 2] = 0.1 * np.sin(2 * np.pi * 30.0 * t)  # outside the band
    value = torque_residual(t, tau, 1.0)
    assert value.joint == 1
    assert value.frequency == pytest.approx(
        3.0, rel=3e-3
    )  # a pure tone; the filter's edge transients move the end crossings
    assert value.rms[1] == pytest.approx(0.3 / np.sqrt(2), rel=0.02)  # the filter's gain at 3 Hz is 1 within 2 %
    assert value.rms[2] < 0.1 * 0.1 / np.sqrt(2) and value.rms[0] == 0.0  # 30 Hz: what passes is the window's edges
    assert value.window == pytest.approx((1.101, 6.099))


def test_the_fit_against_a_log_without_torques_is_none_without_a_warning():
    t = np.arange(0.0, 8.0, 1e-3)
    predicted = np.zeros((t.size, 2))
    predicted[:, 0] = 0.3 * np.sin(2 * np.pi * 3.0 * t)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a plan's log measures no torques: no 0/0 on the way
        assert fit_error(t, predicted, np.zeros_like(predicted), 1.0) is None
        assert fit_error(t, predicted, predicted, 1.0) == 0.0


@pytest.fixture(scope="module")
def replayed():
    return replay(load_scenario("panda-strip"), read_robot_log(FIXTURE))


@pytest.mark.slow
def test_the_nominal_model_rings_at_the_measured_frequency(replayed):
    measured, predicted = replayed.residuals()
    assert measured.frequency == pytest.approx(2.9325, abs=1e-3)
    assert predicted.frequency == pytest.approx(measured.frequency, rel=0.01)  # the target: 3 % nominal
    assert measured.joint == predicted.joint == 3  # joint 4 feels the vertical ringing most
    # the beam's torques themselves ring 1.5 times more than the Franka's filtered estimate (0.84 against
    # 0.56 N·m); seen through the estimate's filter (panda-strip.toml's [measurement]) about as much (0.59)
    raw = torque_residual(replayed.t, replayed.torques, replayed.t_stop)
    assert 1.2 < raw.residual / measured.residual < 1.8
    assert 0.9 < predicted.residual / measured.residual < 1.2


@pytest.mark.slow
def test_the_static_prediction_and_the_tip(replayed):
    # the strip's weight (0.327 kg) on the joints at the first sample; joint 1 is vertical, joint 7 along the flange
    np.testing.assert_allclose(replayed.predicted[0], [0.0, -1.238, -0.416, 1.516, 0.833, 0.283, 0.0], atol=2e-3)
    np.testing.assert_array_equal(replayed.predicted[0], replayed.torques[0])  # the filter starts at rest
    assert replayed.tip_deflection[0] == pytest.approx(0.04415, abs=1e-4)  # m, the static sag of the horizontal strip
    assert replayed.t.shape == replayed.predicted[:, 0].shape == (2888,)


@pytest.mark.slow
def test_the_replay_command_writes_the_prediction(tmp_path, capsys):
    assert main(["replay", "panda-strip", str(FIXTURE), "--out-dir", str(tmp_path), "--json"]) == 0
    record = json.loads(capsys.readouterr().out)["logs"][0]
    assert record["log"] == "panda_strip_ocp_Z_15cm_1_every2ms"
    assert record["measured"]["frequency_hz"] == pytest.approx(2.9325, abs=1e-3)
    # the torque sensors ring 1.45 times more than the filtered external-torque estimate
    assert record["measured_tau_J"]["residual_Nm"] / record["measured"]["residual_Nm"] == pytest.approx(1.45, abs=0.05)
    # panda-strip.toml's measurement filter, and the prediction through it: the beam's own torques ring 1.4 times more
    assert record["measurement"] == {"filter_time_constant_s": pytest.approx(0.038), "filter_gain": 0.864}
    ratio = record["predicted_unfiltered"]["residual_Nm"] / record["predicted"]["residual_Nm"]
    assert ratio == pytest.approx(1.4, abs=0.1)
    table = np.genfromtxt(record["prediction_file"], delimiter=",", names=True)
    assert table.dtype.names[:2] == ("t", "tau_ext_1") and table.dtype.names[-1] == "tip_deflection"
    np.testing.assert_array_equal(table["meas_tau_ext_4"], read_robot_log(FIXTURE).tau_ext[:, 3])


@pytest.mark.slow
def test_a_log_too_short_for_the_metric_is_still_replayed(tmp_path, capsys):
    short = tmp_path / "short.csv"
    with lzma.open(FIXTURE, "rt") as fh:
        short.write_text("".join(fh.readlines()[:1500]))  # 3 s: the window (t_stop + 0.1, t_stop + 5.1) is not inside
    assert main(["replay", "panda-strip", str(short), "--out-dir", str(tmp_path), "--json"]) == 0
    record = json.loads(capsys.readouterr().out)["logs"][0]
    assert record["measured"] is None and "window" in record["note"]
    assert np.genfromtxt(record["prediction_file"], delimiter=",", names=True).size == 1499


def test_a_bad_log_exits_with_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("duration, q[0]\n1, nan\n")
    assert main(["replay", "panda-strip", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.csv" in err


@pytest.mark.slow
def test_identify_recovers_known_parameters_from_a_synthetic_log():
    """A log whose torques are the replay of a beam 3 % softer and damped at ζ₁ = 2 %: the fit finds them."""
    log = read_robot_log(FIXTURE)
    truth = load_scenario(
        "panda-strip", {"beams[0].stiffness_scale": 0.97, "beams[0].damping": {"first_mode_ratio": 0.02}}
    )
    synthetic = dataclasses.replace(log, tau_ext=replay(truth, log).predicted)
    found = identify(load_scenario("panda-strip"), [synthetic])
    # the fit linearises each log once at the model's stiffness: the sag 3 % off costs < 0.1 % in the scale
    assert found.stiffness_scale == pytest.approx(0.97, rel=1e-3)
    assert found.damping_ratio == pytest.approx(0.02, rel=0.02)
    assert found.fit < 0.05  # 0.037: the fit's frozen linearisation (sag, pose) and the filter's window edges
    assert found.stiffness_ci < 1e-3 and found.damping_ci < 1e-3


@pytest.mark.slow
def test_the_identify_command_writes_a_model_every_command_reads(tmp_path, capsys):
    out = tmp_path / "fitted.toml"
    assert main(["identify", "panda-strip", str(FIXTURE), "--out", str(out), "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert 0.95 < record["stiffness_scale"] < 1.05 and 0.005 < record["first_mode_damping_ratio"] < 0.05
    fitted = load_scenario(out)
    assert fitted.parameters["model"]["beams"][0]["stiffness_scale"] == pytest.approx(record["stiffness_scale"])
    seen = measurement_of(fitted)  # the estimate's filter fitted from this log's tau_J and tau_ext
    assert seen.time_constant == pytest.approx(record["measurement"]["filter_time_constant_s"])
    assert 0.02 < seen.time_constant < 0.06 and 0.6 < seen.gain < 1.0
    assert main(["check", str(out)]) == 0
    assert main(["identify", "panda-strip", str(FIXTURE), "--out", str(tmp_path / "missing" / "f.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.slow  # scipy.signal
def test_the_measurement_filter_of_a_tone():
    """A first-order low-pass of time constant T and gain g: amplitude g / sqrt(1 + (ωT)²), lag atan(ωT) / ω."""
    t = np.arange(0.0, 6.0, 1e-3)
    w, T = 2 * np.pi * 3.0, 0.035
    seen = Measurement(T, 0.8).seen(t, np.column_stack([1.0 + np.sin(w * t)]))
    late = t > 1.0  # the filter's start transient (at rest at t = 0) has decayed by exp(-1 / T)
    lag = np.arctan(w * T) / w
    expected = 1.0 + 0.8 / np.hypot(1.0, w * T) * np.sin(w * (t - lag))
    # the 1 ms steps' discretisation (exact decay, trapezoidal input) is second order: 1e-4 of the amplitude at 3 Hz
    np.testing.assert_allclose(seen[late, 0], expected[late], atol=2e-4)
    np.testing.assert_array_equal(Measurement().seen(t, np.column_stack([t])), np.column_stack([t]))


@pytest.mark.slow
def test_fit_measurement_recovers_a_known_filter():
    """The fixture's tau_ext replaced by its tau_J through a known filter: the fit finds it."""
    log = read_robot_log(FIXTURE)
    synthetic = dataclasses.replace(log, tau_ext=Measurement(0.035, 0.8).seen(log.t, log.tau_J))
    found = fit_measurement([synthetic])
    # the fit filters the band-passed window (the metric's edges), not the whole log: 1 % apart
    assert found.time_constant == pytest.approx(0.035, rel=0.01) and found.gain == pytest.approx(0.8, rel=0.01)
    assert found.fit < 0.05


def test_a_bad_measurement_table_is_named_on_loading(capsys):
    """Refused when the model file is read (so `rfemb check` refuses it too), not first in replay."""
    with pytest.raises(ModelError, match="measurement.filter_gain"):
        load_scenario("panda-strip", {"measurement": {"filter_gain": -1.0}})
    with pytest.raises(ModelError, match="filter_time_constant"):
        load_scenario("panda-strip", {"measurement": {"time_constant": 0.01}})
    assert_one_line_error(["check", "panda-strip", "--set", "measurement.filter_gain=0"], "filter_gain", capsys)
    assert measurement_of(load_scenario("panda-strip", {"measurement.filter_gain": 0.5})).gain == 0.5
