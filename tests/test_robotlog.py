"""Robot logs: the reader (formats, bad files named by row and column) and the drives made from them.

The fixture is derived from the public panda-strip measurements (Mamedov et al., ICRA 2023,
arXiv 2210.00578, their `beam_handling` repository; tests/data/README.md)."""

from __future__ import annotations

import gzip
import lzma
from pathlib import Path

import numpy as np
import pytest

from rfemb import ModelError
from rfemb.io import RobotLog, log_drives, read_robot_log
from rfemb.model import Locked, Piecewise

FIXTURE = Path(__file__).parent / "data" / "panda_strip_ocp_Z_15cm_1_every2ms.csv.xz"
GROUPS = ("q", "q_d", "dq", "dq_d", "tau_J", "tau_ext_hat_filtered")


def header(k: int = 2) -> str:
    names = ["duration", "success rate"] + [f"{g}[{i}]" for g in GROUPS for i in range(k)]
    return ", ".join(names)  # spaces after the commas, as the Franka logs have


def write(path: Path, rows: list[str], k: int = 2) -> Path:
    path.write_text("\n".join([header(k)] + rows) + "\n")
    return path


def row(duration: int, value: float = 0.0, k: int = 2) -> str:
    return ",".join([str(duration), "1"] + [repr(value)] * (6 * k))


@pytest.fixture(scope="module")
def log() -> RobotLog:
    return read_robot_log(FIXTURE)


def test_the_fixture_reads_on_its_own_time_base(log):
    assert log.name == "panda_strip_ocp_Z_15cm_1_every2ms"
    assert log.joints == 7 and log.t.shape == (2888,) and log.tau_ext.shape == (2888, 7)
    assert log.t[0] == 0.0
    np.testing.assert_allclose(np.diff(log.t)[:50], 0.002, atol=1e-12)  # every second 1 ms sample
    assert 0.50 <= log.t_stop <= 0.52  # the 0.42 s motion (its name) started at 0.11 s


def test_plain_gzip_and_xz_files_give_the_same_log(tmp_path, log):
    with lzma.open(FIXTURE, "rt") as fh:
        text = fh.read()
    plain = tmp_path / "run.csv"
    plain.write_text(text)
    with gzip.open(tmp_path / "run.csv.gz", "wt", compresslevel=1) as fh:
        fh.write(text)
    for other in (read_robot_log(plain), read_robot_log(tmp_path / "run.csv.gz")):
        assert other.name == "run"
        for key in ("t", "q", "q_d", "dq", "dq_d", "tau_J", "tau_ext"):
            np.testing.assert_array_equal(getattr(other, key), getattr(log, key))


@pytest.mark.parametrize(
    ("rows", "message"),
    [
        ([row(10), row(11, float("nan"))], r"row 2, column `q\[0\]`: found 'nan'; expected a finite number"),
        ([row(10), row(11)[:-4]], r"row 2 has 13 values; expected 14 \(an empty or truncated row\?\)"),
        ([row(10), "", row(12)], r"row 2 has 0 values; expected 14"),
        ([row(10), row(11).replace("0.0", "x", 1)], r"row 2, column `q\[0\]`: found 'x'"),
        ([row(10), row(10)], r"row 2: duration 10 after 10; expected an increasing counter"),
        ([], r"no rows after the header"),
    ],
)
def test_a_bad_row_is_named(tmp_path, rows, message):
    with pytest.raises(ModelError, match=message):
        read_robot_log(write(tmp_path / "bad.csv", rows))


def test_a_missing_column_or_file_is_named(tmp_path):
    path = tmp_path / "cols.csv"
    path.write_text(header().replace("dq_d[1]", "speed") + "\n" + row(1) + "\n")
    with pytest.raises(ModelError, match=r"no `dq_d\[1\]` column; expected dq_d\[0..1\] as for q"):
        read_robot_log(path)
    path.write_text("time, q[0]\n1, 2\n")
    with pytest.raises(ModelError, match="no `duration` column"):
        read_robot_log(path)
    with pytest.raises(ModelError, match="cannot read the robot log"):
        read_robot_log(tmp_path / "missing.csv.xz")
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(ModelError, match="empty robot log"):
        read_robot_log(tmp_path / "empty.csv")


def test_commanded_drives_follow_the_log_with_consistent_derivatives(log):
    drives = log_drives(log)
    assert all(isinstance(d, Piecewise) for d in drives)
    q, qd, qdd = (np.array(v).T for v in zip(*(d(log.t) for d in drives)))
    # the 6-digit logged positions and speeds, fitted by a C2 spline with 10 ms knots
    assert np.abs(q - log.q_d).max() < 5e-5  # rad (quantisation 1e-5)
    assert np.abs(qd - log.dq_d).max() < 0.02  # rad/s (the commanded accelerations jump every 10 ms)
    # q' and q'' are the derivatives of q: central differences over 1e-5 s agree to their own error
    h = 1e-5
    t = np.linspace(0.12, 0.5, 77)
    for d in drives:
        (qm, vm, _), (qp, vp, _), (_, v, a) = d(t - h), d(t + h), d(t)
        np.testing.assert_allclose((qp - qm) / (2 * h), v, atol=1e-8)
        np.testing.assert_allclose((vp - vm) / (2 * h), a, atol=1e-5)
    rest = [d(np.array([0.0, 0.05, log.t_stop + 0.01, 5.0])) for d in drives]
    for (pos, vel, acc), first in zip(rest, log.q_d[0]):
        assert pos[0] == pos[1] and vel[:2].tolist() == [0.0, 0.0] and acc[:2].tolist() == [0.0, 0.0]
        assert np.abs(pos[0] - first) < 5e-5
        assert pos[2] == pos[3] and vel[2:].tolist() == [0.0, 0.0] and acc[2:].tolist() == [0.0, 0.0]


def test_a_log_without_motion_gives_locked_drives(tmp_path):
    log = read_robot_log(write(tmp_path / "still.csv", [row(5), row(6)]))
    assert log.t_stop is None
    assert log_drives(log) == [Locked(0.0), Locked(0.0)]


def test_bad_drive_options_are_refused(log):
    with pytest.raises(ModelError, match="`signal` must be one of commanded, measured"):
        log_drives(log, signal="desired")
    with pytest.raises(ModelError, match="knot_spacing"):
        log_drives(log, knot_spacing=0.0)
