"""rfemb study: grids over model parameters on a real Dask LocalCluster (loopback), resumable.

One two-worker cluster serves the module; a test that needs the default local cluster of
`rfemb study` runs the command as a subprocess. Every test checks that it leaves no
process behind.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")
psutil = pytest.importorskip("psutil")

pytestmark = pytest.mark.cluster  # Dask clusters (a shared one and some of their own): slow too

from conftest import assert_one_line_error
from rfemb import studies
from rfemb._errors import ModelError
from rfemb.analysis import residual_vibration
from rfemb.cli import main
from rfemb.io import load_scenario
from rfemb.io._modelfile import SHIPPED_DIR
from rfemb.studies import _cluster
from rfemb.studies._executor import DaskCluster, Processes, Serial, chunked, local, run_chunks

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "study_planar.toml"
DAMPING, SCALE = "beams[0].damping.per_sde", "beams[0].stiffness_scale"


@pytest.fixture(scope="module")
def client():
    """A two-worker LocalCluster on 127.0.0.1 (the library's own), kernels loaded."""
    before = set(psutil.Process().children(recursive=True))
    with studies.study_client(workers=2) as c:
        yield c
    _assert_no_new_processes(before)


def _assert_no_new_processes(before: set, timeout: float = 10.0) -> None:
    """Every child process started since `before` ends within `timeout` s (else killed, and the test fails)."""
    new = [p for p in psutil.Process().children(recursive=True) if p not in before and not _resource_tracker(p)]
    _, alive = psutil.wait_procs(new, timeout=timeout)
    for p in alive:
        p.kill()
    assert not alive, f"processes left behind: {alive}"


def _resource_tracker(process) -> bool:
    """multiprocessing's resource tracker: one per interpreter, started by the first spawn, ends with it."""
    with contextlib.suppress(psutil.Error):
        return "multiprocessing.resource_tracker" in " ".join(process.cmdline())
    return False


def spec_of(*params: str, chunk: int = studies.DEFAULT_CHUNK) -> studies.StudySpec:
    """A planar study from ``--param`` texts."""
    spec = studies.StudySpec("planar", (), chunk=chunk)
    return spec.with_parameters([studies.parse_param_option(p) for p in params])


def write_spec(path: Path, parameters: str, chunk: int = studies.DEFAULT_CHUNK) -> Path:
    path.write_text(f'model = "planar"\n[parameters]\n{parameters}\n[settings]\nchunk = {chunk}\n')
    return path


def serial_rows(study: studies.Study) -> list[list[str]]:
    """The table's rows from every chunk evaluated in this process, in case order."""
    outcomes = sorted((o for c in study.chunks() for o in studies.evaluate_chunk(c)), key=lambda o: o.index)
    return [study.row(o) for o in outcomes]


# --------------------------------------------------------------------------- spec and grid


def test_grid_is_the_cartesian_product_in_spec_order(tmp_path):
    path = write_spec(
        tmp_path / "s.toml",
        '"braking.time" = {start = 0.4, stop = 0.5, step = 0.05}\n'
        f'"{DAMPING}" = [1, 2.5]\n"{SCALE}" = {{start = 0.9, stop = 1.1, num = 3}}',
    )
    spec = studies.read_spec(path)
    assert spec.keys == ("braking.time", DAMPING, SCALE)
    assert spec.parameters[0][1] == pytest.approx((0.4, 0.45, 0.5), abs=1e-15)
    assert spec.parameters[2][1] == pytest.approx((0.9, 1.0, 1.1), abs=1e-15)
    cases = list(spec.cases())
    assert spec.n_cases == len(cases) == 18
    assert cases[0] == (0, {"braking.time": 0.4, DAMPING: 1, SCALE: 0.9})
    assert cases[1][1][SCALE] == 1.0 and cases[3][1][DAMPING] == 2.5 and cases[6][1]["braking.time"] == 0.45
    study = studies.prepare_study(spec)
    # batched: one group per (damping, scale), its braking lengths together
    assert [c.indices for c in study.chunks()][:2] == [[0, 6, 12], [1, 7, 13]]
    assert all(c.batched for c in study.chunks()) and len(study.chunks()) == 6
    assert len(set(study.case_ids)) == 18 and study.case_ids[0].startswith("00-")


def test_param_options_and_a_spec_made_of_them():
    assert studies.parse_param_option("beams[0].damping.per_sde=1,2.5,3") == (DAMPING, (1, 2.5, 3))
    assert studies.parse_param_option("braking.time=0.3:0.5:3") == ("braking.time", (0.3, 0.4, 0.5))
    assert studies.parse_param_option("beams[0].rfe=planar,classical")[1] == ("planar", "classical")
    assert studies.parse_param_option("x=true,false, 2 ,500 ms")[1] == (True, False, 2, "500 ms")
    # ':' makes a range only between three numbers; text may hold it
    assert studies.parse_param_option("robot.urdf=rfemb:robots/gantry_arm.urdf")[1] == ("rfemb:robots/gantry_arm.urdf",)
    assert studies.parse_param_option("robot.urdf=rfemb:a.urdf,b:c:d")[1] == ("rfemb:a.urdf", "b:c:d")
    assert studies.parse_param_option("x=0.3:0.5:3,1")[1] == ("0.3:0.5:3", 1)
    spec = spec_of("braking.time=0.4,0.5", f"{DAMPING}=1,2", chunk=7)
    assert spec.n_cases == 4 and spec.chunk == 7 and spec.model == "planar"


def test_the_example_has_at_least_a_thousand_cases():
    spec = studies.read_spec(EXAMPLE)
    assert spec.n_cases >= 1000 and spec.model == "planar" and studies.BRAKING in spec.keys


def test_digest_and_case_ids_follow_the_spec():
    a, b = (studies.prepare_study(spec_of("braking.time=0.4,0.5")) for _ in range(2))
    c = studies.prepare_study(spec_of("braking.time=0.4,0.55"))
    assert a.digest == b.digest and a.case_ids == b.case_ids
    assert c.digest != a.digest and c.case_ids[0] == a.case_ids[0] and c.case_ids[1] != a.case_ids[1]


# --------------------------------------------------------------------------- the executor


def test_chunked_cuts_consecutive_slices():
    assert chunked(list(range(7)), 3) == [[0, 1, 2], [3, 4, 5], [6]]
    arrays = chunked(np.arange(5.0), 2)
    assert [a.tolist() for a in arrays] == [[0, 1], [2, 3], [4]] and all(isinstance(a, np.ndarray) for a in arrays)
    assert chunked([], 4) == []


@pytest.mark.parametrize("where", ["serial", "processes", "dask"])  # processes first: forked before the cluster starts
def test_the_executor_runs_chunks_anywhere_with_the_same_results(where, request):
    """`sum` of each chunk on every backend: callbacks in chunk order when asked; a failed
    chunk (sum of a number and a text: TypeError) is reported and the others run, or raised."""
    backend = {
        "serial": Serial,
        "processes": lambda: Processes(2),
        "dask": lambda: DaskCluster(request.getfixturevalue("client"), "rfemb-test"),
    }[where]()
    calls = []
    run_chunks(sum, chunked(list(range(10)), 3), lambda i, r: calls.append((i, r)), backend=backend, ordered=True)
    assert calls == [(0, 3), (1, 12), (2, 21), (3, 9)]
    done, failed = [], []
    run_chunks(
        sum,
        [[1], [2, "x"], [3]],
        lambda i, r: done.append((i, r)),
        backend=backend,
        on_failure=lambda i, err: failed.append((i, type(err))),
    )
    assert sorted(done) == [(0, 1), (2, 3)] and failed == [(1, TypeError)]
    with pytest.raises(TypeError):
        run_chunks(sum, [[1], [2, "x"]], lambda i, r: None, backend=backend)
    run_chunks(sum, [], lambda i, r: pytest.fail("no chunk, no call"), backend=backend)


def test_local_is_this_process_for_one_job():
    assert isinstance(local(1), Serial) and local(3) == Processes(3)


# --------------------------------------------------------------------------- results


@pytest.mark.parametrize(
    "params",
    [
        ("braking.time=0.42:0.5:5", f"{SCALE}=-1,1.0,1.2"),  # batched sweeps
        (f"{DAMPING}=1,4", f"{SCALE}=-1,1.1"),
    ],
)  # one simulation per case
def test_table_equals_a_serial_evaluation_and_records_errors(client, tmp_path, params):
    study = studies.prepare_study(spec_of(*params, chunk=4))
    out = tmp_path / "t.csv"
    summary = studies.run_study(study, out, client)
    table = studies.read_table(out)
    assert table.columns == study.columns() and table.column("case_id") == list(study.case_ids)
    # the cluster's rows are the in-process evaluation of the same chunks, bit for bit
    assert table.rows == serial_rows(study)
    bad = [float(s) < 0 for s in table.column(SCALE)]
    assert table.column("status") == ["error" if b else "ok" for b in bad]
    errors = [e for e, b in zip(table.column("error"), bad) if b]
    assert errors and set(errors) == {
        "ModelFileError: planar: beams[0].stiffness_scale: found -1; expected a number > 0"
    }
    assert summary.n_errors == sum(bad) and summary.n_ok == study.spec.n_cases - sum(bad)
    assert summary.cases_computed == study.spec.n_cases and summary.cases_reused == 0
    assert json.loads(studies.summary_path(out).read_text())["cases_computed"] == study.spec.n_cases


def test_rows_equal_independent_simulations_of_their_parameters(client, tmp_path):
    """Each row is its own parameters' simulation: every case loaded and simulated alone.
    The batched sweep shares phase A with its chunk (another step partition than a lone
    run): integration error only, measured ≤ 1e-7 relative; allow 1e-6."""
    study = studies.prepare_study(
        spec_of("braking.time=0.44,0.47,0.509", f"{DAMPING}=1,3", f"{SCALE}=0.9,1.1", chunk=2)
    )
    out = tmp_path / "t.csv"
    studies.run_study(study, out, client)
    table = studies.read_table(out)
    for (_, values), row in zip(study.spec.cases(), table.rows):
        scenario = load_scenario("planar", values)
        vib = residual_vibration(
            scenario.simulate(),
            scenario.window,
            frame=scenario.tip_frame,
            vertical=scenario.vertical,
            joints=scenario.residual_joints,
        )
        got = dict(zip(table.columns, row))
        assert got["status"] == "ok" and got["method"] == "modal"
        assert float(got["residual_tip_range_mm"]) == pytest.approx(vib.tip_range * 1e3, rel=1e-6)
        assert float(got["residual_joint_range_mrad_4"]) == pytest.approx(vib.joint_range[3] * 1e3, rel=1e-6)


def test_the_models_integrator_is_honoured(client, tmp_path):
    """A model asking for another integrator than the sweep's "modal" gets it: its braking
    lengths run one by one, each exactly as the case loaded and simulated on its own."""
    study = studies.prepare_study(spec_of("braking.time=0.45,0.5", "simulation.method=modal-radau"))
    out = tmp_path / "t.csv"
    studies.run_study(study, out, client)
    table = studies.read_table(out)
    assert table.column("method") == ["modal-radau"] * 2
    for (_, values), tip in zip(study.spec.cases(), table.column("residual_tip_range_mm")):
        scenario = load_scenario("planar", values)
        vib = residual_vibration(
            scenario.simulate(),
            scenario.window,
            frame=scenario.tip_frame,
            vertical=scenario.vertical,
            joints=scenario.residual_joints,
        )
        assert float(tip) == vib.tip_range * 1e3


def test_every_braking_value_meets_the_model_files_rules_wherever_it_sits():
    """In a batched chunk each case's braking length is the model file's: an invalid one
    is the error the model file gives for it loaded alone, a valid one in other notation
    ("500 ms") is read as such; and each row is the same in either order of the values."""
    values = ["0.5", "-0.1", "0", "5", "abc", "true", "500 ms"]

    def rows_by_value(order):
        study = studies.prepare_study(spec_of("braking.time=" + ",".join(order)))
        assert [c.batched for c in study.chunks()] == [True]
        return {row[1]: row[2:] for row in serial_rows(study)}

    forward = rows_by_value(values)
    assert rows_by_value(values[::-1]) == forward
    for text, (status, *_, error) in forward.items():
        try:
            load_scenario("planar", {"braking.time": studies.parse_param_option(f"b={text}")[1][0]})
            expected = ""
        except ModelError as err:
            expected = f"{type(err).__name__}: {' '.join(str(err).split())}"
        assert (status, error) == ("error" if expected else "ok", expected), text
    assert [text for text in values if forward[text][0] == "ok"] == ["0.5", "500 ms"]
    assert forward["500 ms"] == forward["0.5"]


def test_a_fixed_end_time_runs_each_case_as_loaded_alone():
    """A model with an absolute simulation.t_end: the sweep would move the end with each
    case's stop, so the cases run one by one, each exactly as loaded and simulated alone."""
    study = studies.prepare_study(spec_of("braking.time=0.45,0.5", "simulation.t_end=2.2"))
    for (_, values), row in zip(study.spec.cases(), serial_rows(study)):
        scenario = load_scenario("planar", values)
        assert scenario.t_end == 2.2
        vib = residual_vibration(
            scenario.simulate(),
            scenario.window,
            frame=scenario.tip_frame,
            vertical=scenario.vertical,
            joints=scenario.residual_joints,
        )
        assert float(dict(zip(study.columns(), row))["residual_tip_range_mm"]) == vib.tip_range * 1e3


def test_a_killed_worker_loses_nothing(client, tmp_path):
    """SIGKILL a worker while it runs a chunk: Dask reruns the chunk elsewhere, the table is
    complete and equals an undisturbed run's, byte for byte."""
    study = studies.prepare_study(spec_of("braking.time=0.35:0.75:30", f"{DAMPING}=1,2,4", chunk=3))
    reference = tmp_path / "reference.csv"
    studies.run_study(study, reference, client)
    pids_before = client.run(os.getpid)
    killed = []

    def kill_a_busy_worker(done, total, computed, elapsed):
        if killed:
            return
        busy = [w for w, keys in client.processing().items() if keys]
        assert busy, "no worker is running a chunk"
        os.kill(pids_before[busy[0]], signal.SIGKILL)
        killed.append(busy[0])

    out = tmp_path / "t.csv"
    summary = studies.run_study(study, out, client, on_progress=kill_a_busy_worker)
    assert summary.cases_computed == study.spec.n_cases and summary.n_errors == 0
    assert out.read_bytes() == reference.read_bytes()
    assert killed and pids_before[killed[0]] not in client.run(os.getpid).values()


def test_resume_after_the_process_was_killed(client, tmp_path):
    """SIGKILL `rfemb study` (default local cluster) once rows are written; its workers go
    with it; `--resume` computes exactly the missing cases and the table equals an
    uninterrupted run's, byte for byte."""
    spec = write_spec(
        tmp_path / "s.toml",
        f'"braking.time" = {{start = 0.3, stop = 0.8, num = 60}}\n"{DAMPING}" = [1, 2, 3, 5]',
        chunk=6,
    )
    n_cases = 240
    out = tmp_path / "t.csv"
    argv = [sys.executable, "-m", "rfemb.cli", "study", str(spec), "--out", str(out), "--workers", "1", "--quiet"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        rows_written = _wait_for_rows(out, 60, proc)
        family = proc_family(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    _, alive = psutil.wait_procs(family, timeout=15)  # the cluster's processes end with their parent
    for p in alive:
        p.kill()
    assert not alive, f"the killed study left processes behind: {alive}"
    kept = len(studies.read_table(out).rows)
    assert rows_written <= kept < n_cases
    address = client.scheduler.address
    assert main(["study", str(spec), "--out", str(out), "--resume", "--scheduler", address, "--quiet"]) == 0
    summary = json.loads(studies.summary_path(out).read_text())
    assert summary["cases_reused"] == kept and summary["cases_computed"] == n_cases - kept
    reference = tmp_path / "reference.csv"
    assert main(["study", str(spec), "--out", str(reference), "--scheduler", address, "--quiet"]) == 0
    assert out.read_bytes() == reference.read_bytes()
    # resuming a complete table computes nothing and changes nothing
    assert main(["study", str(spec), "--out", str(out), "--resume", "--scheduler", address, "--quiet"]) == 0
    assert json.loads(studies.summary_path(out).read_text())["cases_computed"] == 0
    assert out.read_bytes() == reference.read_bytes()


def _wait_for_rows(path: Path, timeout: float, proc) -> int:
    """Data rows in `path` once at least 3 chunks' worth are there (the subprocess is running)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read().decode()
        if path.exists():
            lines = [line for line in path.read_text().split("\n")[:-1] if line and not line.startswith("#")]
            if len(lines) - 1 >= 18:
                return len(lines) - 1
        time.sleep(0.01)
    raise AssertionError("no rows were written in time")


def proc_family(pid: int) -> list:
    return psutil.Process(pid).children(recursive=True)


BREAK_ODD_CHUNKS = """
import rfemb.studies._evaluate as evaluate
evaluate._unbroken = evaluate._evaluate_batched
def _broken(chunk):
    if chunk.number % 2:
        raise AttributeError("module 'rfemb.analysis._sweep' has no attribute 'braking_sweep' "
                             "(a worker with other code)")
    return evaluate._unbroken(chunk)
evaluate._evaluate_batched = _broken
"""
REPAIR = "import rfemb.studies._evaluate as evaluate\nevaluate._evaluate_batched = evaluate._unbroken\n"


def test_a_failed_task_is_no_error_row_and_resume_computes_it(client, tmp_path):
    """A task that fails on the cluster, not in a case (here every odd chunk raises on the
    workers, as on a worker with other code, also after Dask's retries), writes no rows:
    the study ends the other chunks, keeps their rows and stops with StudyInterrupted;
    --resume then computes the failed chunks, and the table is an undisturbed run's."""
    study = studies.prepare_study(spec_of("braking.time=0.4:0.6:8", chunk=2))  # 4 chunks
    out = tmp_path / "t.csv"
    client.wait_for_workers(2)  # a worker restarted by an earlier test is there too
    client.run(exec, BREAK_ODD_CHUNKS, {})
    try:
        with pytest.raises(
            studies.StudyInterrupted,
            match=r"2 of 4 tasks failed on the Dask cluster, not in a case "
            r"\(chunk 1: AttributeError: .*\); the table keeps 4 of 8 "
            r"cases: rerun with --resume",
        ):
            studies.run_study(study, out, client)
    finally:
        client.run(exec, REPAIR, {})
    table = studies.read_table(out)
    kept = {c.number for c in study.chunks() if set(c.indices) <= {study.case_ids.index(r[0]) for r in table.rows}}
    assert kept == {0, 2} and len(table.rows) == 4 and set(table.column("status")) == {"ok"}
    summary = studies.run_study(study, out, client, resume=True)
    assert (summary.cases_reused, summary.cases_computed, summary.n_ok) == (4, 4, 8)
    assert studies.read_table(out).rows == serial_rows(study)


def test_retry_errors_recomputes_the_error_rows(client, tmp_path):
    """--resume keeps error rows; with retry_errors their cases are computed again (here a
    row turned into an error, as a failure recorded by an older rfemb would be)."""
    study = studies.prepare_study(spec_of("braking.time=0.45,0.5,0.55", chunk=2))
    reference, out = tmp_path / "reference.csv", tmp_path / "t.csv"
    studies.run_study(study, reference, client)
    lines = reference.read_text().splitlines(keepends=True)
    at = next(i for i, line in enumerate(lines) if line.startswith(study.case_ids[1]))
    cells = lines[at].rstrip("\n").split(",")
    cells[2:] = ["error", "", "", "", "", "SimulationError: a failure of another version"]
    lines[at] = ",".join(cells) + "\n"
    out.write_text("".join(lines))
    assert studies.run_study(study, out, client, resume=True).cases_computed == 0
    assert studies.read_table(out).column("status") == ["ok", "error", "ok"]
    summary = studies.run_study(study, out, client, resume=True, retry_errors=True)
    assert (summary.cases_reused, summary.cases_computed, summary.n_errors) == (2, 1, 0)
    assert out.read_bytes() == reference.read_bytes()
    with pytest.raises(ModelError, match="resume=True"):
        studies.run_study(study, out, client, retry_errors=True)


def test_table_and_summary_follow_the_umask(client, tmp_path):
    """Both files are written through rfemb.io.atomic_path: permissions from the umask."""
    out = tmp_path / "t.csv"
    old = os.umask(0o027)
    try:
        studies.run_study(studies.prepare_study(spec_of("braking.time=0.45")), out, client)
    finally:
        os.umask(old)
    assert [p.stat().st_mode & 0o777 for p in (out, studies.summary_path(out))] == [0o640, 0o640]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.csv", "t.summary.json"]  # no temporary file left


def test_a_lost_cluster_stops_the_study_and_keeps_its_rows(client, tmp_path):
    """Tasks cancelled under the study (as when the cluster goes away) stop it with
    StudyInterrupted, not with error rows; the rows written stay and --resume completes them."""
    study = studies.prepare_study(spec_of("braking.time=0.35:0.75:20", f"{DAMPING}=1,2", chunk=4))

    def cancel_everything(*progress):
        client.cancel([distributed.Future(key, client) for key in list(client.futures)])

    out = tmp_path / "t.csv"
    with pytest.raises(studies.StudyInterrupted, match="rerun with --resume"):
        studies.run_study(study, out, client, on_progress=cancel_everything)
    table = studies.read_table(out)
    assert 0 < len(table.rows) < study.spec.n_cases and set(table.column("status")) == {"ok"}
    summary = studies.run_study(study, out, client, resume=True)
    assert summary.cases_reused == len(table.rows) and summary.n_ok == study.spec.n_cases


def test_a_model_file_next_to_the_spec(client, tmp_path):
    """`model` is a path relative to the spec; the workers load the file; a changed file is
    another study (its SHA-256 is part of the digest), so --resume refuses its old table."""
    shipped = SHIPPED_DIR / "planar.toml"
    (tmp_path / "models").mkdir()
    model = tmp_path / "models" / "mine.toml"
    model.write_text(shipped.read_text().replace("damping = { per_sde = 1.0 }", "damping = { per_sde = 2.0 }"))
    spec_file = tmp_path / "s.toml"
    spec_file.write_text('model = "models/mine.toml"\n[parameters]\n"braking.time" = [0.45, 0.5]\n')
    spec = studies.read_spec(spec_file)
    assert spec.model == str(model.resolve())
    out = tmp_path / "t.csv"
    studies.run_study(studies.prepare_study(spec), out, client)
    same = studies.prepare_study(
        studies.spec_from_mapping({"model": "planar", "parameters": {"braking.time": [0.45, 0.5], DAMPING: [2.0]}})
    )
    mine = studies.read_table(out)
    assert mine.column("residual_tip_range_mm") == [row[4] for row in serial_rows(same)]
    model.write_text(model.read_text().replace("per_sde = 2.0", "per_sde = 3.0"))
    with pytest.raises(ModelError, match="made by another study \\(model_id differ\\)"):
        studies.run_study(studies.prepare_study(studies.read_spec(spec_file)), out, client, resume=True)


# --------------------------------------------------------------------------- resume refusals


def test_resume_refuses_a_table_of_another_study(client, tmp_path, capsys):
    out = tmp_path / "t.csv"
    address = client.scheduler.address
    assert (
        main(["study", "--param", "braking.time=0.45,0.5", "--out", str(out), "--scheduler", address, "--quiet"]) == 0
    )
    capsys.readouterr()
    assert_one_line_error(
        ["study", "--param", "braking.time=0.45,0.55", "--out", str(out), "--resume", "--scheduler", address],
        "made by another study (parameters differ)",
        capsys,
    )
    assert_one_line_error(
        ["study", "--param", "braking.time=0.45,0.5", "--out", str(out), "--scheduler", address],
        "exists; pass --resume",
        capsys,
    )
    lines = out.read_text().splitlines()
    lines[-1] = "1-0123456789" + lines[-1][lines[-1].index(",") :]
    out.write_text("\n".join(lines) + "\n")
    assert_one_line_error(
        ["study", "--param", "braking.time=0.45,0.5", "--out", str(out), "--resume", "--scheduler", address],
        "is not a case of this study",
        capsys,
    )


# --------------------------------------------------------------------------- command line


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--out", "t.csv"], "give a study spec"),
        (["missing.toml", "--out", "t.csv"], "does not exist"),
        (["--param", "braking.time", "--out", "t.csv"], "expected KEY=V1,V2"),
        (["--param", "braking.time=0.5:0.4:3", "--out", "t.csv"], "start must be < stop"),
        (["--param", "braking.time=0.4:0.5:1", "--out", "t.csv"], "expected an integer ≥ 2"),
        (["--param", "braking.time=0.4,0.4", "--out", "t.csv"], "values repeat"),
        (["--param", "braking.time=0.4:0.5:2000000", "--out", "t.csv"], "at most 1000000"),
        (["--param", "braking.tme=0.4,0.5", "--out", "t.csv"], "did you mean 'time'?"),
        (["--param", "beams[0].stiffness_scale=-1,-2", "--out", "t.csv"], "no value gives a valid model"),
        (["--param", "braking.time=0.4", "--out", "t.csv", "--workers", "0"], "--workers must be ≥ 1"),
        (
            ["--param", "braking.time=0.4", "--out", "t.csv", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"],
            "not allowed with argument",
        ),
        (["--param", "braking.time=0.4", "--out", "t.csv", "--plot", "p.xyz"], "unknown image format"),
        (["--param", "braking.time=0.5,", "--out", "t.csv"], "empty value in '0.5,'"),
        (["--param", "braking.time=0.4:0.5", "--out", "t.csv"], "expected START:STOP:NUM"),
        (
            ["--param", "braking.time=0.4", "--param", "braking.time=0.5", "--out", "t.csv"],
            "parameter 'braking.time' is given twice",
        ),
        (
            ["--param", "braking.time=0.4", "--out", "t.parquet"],
            "a study table is CSV; expected a file name ending in .csv",
        ),
        (["--param", "braking.time=0.4", "--out", "t.csv", "--scheduler", "garbage"], "expected tcp://HOST:PORT"),
        (
            ["--param", "braking.time=0.4", "--out", "t.csv", "--scheduler", "tcp://host:99999"],
            "expected tcp://HOST:PORT",
        ),
        (["--param", "braking.time=0.4", "--out", "t.csv", "--scheduler", "host:8786"], "expected tcp://HOST:PORT"),
        (["--param", "braking.time=0.4", "--out", "t.csv", "--retry-errors"], "add --resume"),
        (["--param", "braking.time=0.4", "--out", "t.csv", "--start-timeout", "0"], "--start-timeout must be > 0"),
    ],
)
def test_bad_input_is_a_one_line_error(argv, fragment, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert_one_line_error(["study", *argv], fragment, capsys)


@pytest.mark.parametrize(
    "text, fragment",
    [
        ('model = "planar"\nparamters = {}\n', "unknown key 'paramters' (did you mean 'parameters'?)"),
        ('model = "planar"\n[parameters]\n', "expected a table of at least one key path"),
        ('model = "planar"\n[parameters]\n"braking.time" = []\n', "empty list"),
        (
            'model = "planar"\n[parameters]\n"braking.time" = {start = 0.4, stop = 0.5, step = 0}\n',
            "expected a number > 0",
        ),
        (
            'model = "planar"\n[parameters]\n"braking.time" = {start = 0.4, stop = 0.5}\n',
            "expected start, stop and num",
        ),
        ('model = "planar"\n[parameters]\n"braking.time" = [0.4]\n[settings]\nchunks = 3\n', "did you mean 'chunk'"),
        ('model = "planar"\n[parameters]\n"braking.time" = [0.4]\n[settings]\nmetrics = ["tip"]\n', "settings.metrics"),
        ('model = "planar"\n[parameters\n', "invalid TOML"),
        (
            'model = "planar"\n[parameters]\nbraking.time = [0.4, 0.5]\n',
            'parameters.braking: found a table, not values; key paths must be quoted: "braking.time" = [...]',
        ),
        (
            'model = "planar"\n[parameters]\nbraking.time = {start = 0.4, stop = 0.5, num = 3}\n',
            'key paths must be quoted: "braking.time" = [...]',
        ),
    ],
)
def test_bad_spec_is_a_one_line_error(text, fragment, capsys, tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(text)
    assert_one_line_error(["study", str(spec), "--out", str(tmp_path / "t.csv")], fragment, capsys)


def test_progress_line_plot_and_summary(client, tmp_path, capsys):
    """Progress on stderr (last line at 100 %), a line plot over braking.time and a heat map
    of a 2-D grid without it; --quiet silences the progress."""
    address = client.scheduler.address
    lines_png, heat_png = tmp_path / "lines.png", tmp_path / "heat.png"
    assert (
        main(
            [
                "study",
                "--param",
                "braking.time=0.4:0.6:12",
                "--param",
                f"{DAMPING}=1,2",
                "--out",
                str(tmp_path / "a.csv"),
                "--scheduler",
                address,
                "--plot",
                str(lines_png),
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert captured.err.splitlines()[-1].startswith("study: 24/24 cases (100 %)") and "cases/s" in captured.err
    assert "24 cases (24 ok, 0 errors)" in captured.out
    assert (
        main(
            [
                "study",
                "--param",
                f"{DAMPING}=1,2",
                "--param",
                f"{SCALE}=0.9,1.1",
                "--out",
                str(tmp_path / "b.csv"),
                "--scheduler",
                address,
                "--plot",
                str(heat_png),
                "--quiet",
            ]
        )
        == 0
    )
    assert capsys.readouterr().err == ""
    for png in (lines_png, heat_png):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    summary = json.loads(studies.summary_path(tmp_path / "b.csv").read_text())
    assert summary["wall_time_s"] > summary["compute_time_s"] > 0  # the whole command, the cases


def test_text_values_are_plotted_as_categories(client, tmp_path, capsys):
    """A text parameter on the heat map's axis (here simulation.method against the damping):
    one tick per value, in grid order; the command succeeds."""
    png = tmp_path / "pm.png"
    assert (
        main(
            [
                "study",
                "--param",
                "simulation.method=modal,modal-radau",
                "--param",
                f"{DAMPING}=1,2",
                "--out",
                str(tmp_path / "pm.csv"),
                "--scheduler",
                client.scheduler.address,
                "--plot",
                str(png),
                "--quiet",
            ]
        )
        == 0
    )
    assert "4 cases (4 ok, 0 errors)" in capsys.readouterr().out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def synthetic_table(options: dict) -> studies.StudyTable:
    """A table of `options` ({key: value texts}), every case ok, its tip range 1 + its index (mm)."""
    rows = [
        [f"{i}-id", *values, "ok", repr(1.0 + i), "modal", "", ""]
        for i, values in enumerate(itertools.product(*options.values()))
    ]
    columns = ["case_id", *options, "status", "residual_tip_range_mm", "method", "fallback", "error"]
    return studies.StudyTable({"parameters": options, "model": "planar", "n_cases": len(rows)}, columns, rows)


def tick_labels(axis) -> list[str]:
    return [t.get_text() for t in axis.get_ticklabels()]


def test_plot_axes_of_categories_and_numbers(tmp_path):
    """Text and true/false values: categories 0, 1, ... in grid order, labelled by value;
    numbers stay numbers; lines are labelled by the other parameters' values."""
    fig = studies.plot_study(
        synthetic_table({"simulation.method": ["modal", "modal-radau", "Radau"]}), tmp_path / "a.png"
    )
    (line,) = fig.axes[0].get_lines()
    assert tick_labels(fig.axes[0].xaxis) == ["modal", "modal-radau", "Radau"]
    assert list(line.get_xdata()) == [0, 1, 2] and list(line.get_ydata()) == [1, 2, 3]
    fig = studies.plot_study(
        synthetic_table({"simulation.method": ["modal", "Radau"], "braking.time": ["0.5", "0.4"]}), tmp_path / "b.svg"
    )
    lines = fig.axes[0].get_lines()
    assert [ln.get_label() for ln in lines] == ["simulation.method = modal", "simulation.method = Radau"]
    assert [list(ln.get_xdata()) for ln in lines] == [[0.4, 0.5]] * 2 and list(lines[1].get_ydata()) == [4, 3]
    fig = studies.plot_study(synthetic_table({"flag": ["true", "false"], DAMPING: ["1", "2.5"]}), tmp_path / "c.png")
    ax = fig.axes[0]
    assert tick_labels(ax.yaxis) == ["true", "false"] and ax.get_xlabel() == DAMPING
    assert np.asarray(ax.collections[0].get_array()).reshape(2, 2).tolist() == [[1, 2], [3, 4]]
    assert all(p.stat().st_size > 5_000 for p in tmp_path.iterdir())


def test_a_study_without_an_ok_case_succeeds_without_its_plot(client, tmp_path, capsys):
    """Every case an error row: the study is complete (exit 0); the plot is a warning line."""
    png = tmp_path / "p.png"
    assert (
        main(
            [
                "study",
                "--param",
                "braking.time=1.5",
                "--param",
                "braking.equivalent_time=0.5",
                "--out",
                str(tmp_path / "t.csv"),
                "--scheduler",
                client.scheduler.address,
                "--plot",
                str(png),
                "--quiet",
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert captured.err == f"rfemb: warning: no case succeeded: {str(png)!r} not written\n"
    assert "1 cases (0 ok, 1 errors)" in captured.out and not png.exists()


# --------------------------------------------------------------------------- the cluster


def assert_cluster_error(argv, fragment: str, capsys) -> None:
    """`rfemb argv` exits 1 with nothing on stdout and one `rfemb: error:` line naming `fragment`."""
    assert main(argv) == 1
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert captured.out == "" and len(lines) == 1 and lines[0].startswith("rfemb: error:") and fragment in lines[0], (
        captured.err
    )


def test_a_refused_resume_starts_no_cluster(client, tmp_path, capsys, monkeypatch):
    out = tmp_path / "t.csv"
    studies.run_study(studies.prepare_study(spec_of("braking.time=0.45,0.5")), out, client)
    monkeypatch.setattr(studies, "study_client", lambda **options: pytest.fail("the cluster was started"))
    assert_one_line_error(
        ["study", "--param", "braking.time=0.45,0.55", "--out", str(out), "--resume", "--workers", "1"],
        "made by another study (parameters differ)",
        capsys,
    )


def test_a_silent_scheduler_is_a_one_line_error_in_time(tmp_path, capsys):
    """A port that accepts connections but never answers (Dask's own Client would wait for
    its handshake forever): one line, exit 1, within the timeout."""
    with socket.create_server(("127.0.0.1", 0)) as server:
        address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
        started = time.monotonic()
        assert_cluster_error(
            [
                "study",
                "--param",
                "braking.time=0.45",
                "--out",
                str(tmp_path / "t.csv"),
                "--scheduler",
                address,
                "--start-timeout",
                "0.5",
            ],
            f"no Dask scheduler answered at {address} within 0.5 s",
            capsys,
        )
    assert time.monotonic() - started < 10 and not (tmp_path / "t.csv").exists()


def test_a_local_cluster_that_does_not_start_in_time():
    """Workers that cannot start within the timeout: ClusterError, and no process stays."""
    before = set(psutil.Process().children(recursive=True))
    with (
        pytest.raises(studies.ClusterError, match="the local Dask cluster of 1 worker did not start"),
        studies.study_client(workers=1, timeout=0.01),
    ):
        pass
    _assert_no_new_processes(before)


def test_workers_with_another_rfemb_are_refused(client, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(_cluster, "__version__", "0.0.0+other")
    out = tmp_path / "t.csv"
    assert_cluster_error(
        ["study", "--param", "braking.time=0.45", "--out", str(out), "--scheduler", client.scheduler.address],
        "workers run another rfemb",
        capsys,
    )
    assert not out.exists()


@pytest.mark.filterwarnings("ignore:Port .* is already in use:UserWarning")  # this scheduler's unused HTTP server
def test_a_scheduler_without_workers_is_refused():
    with (
        distributed.LocalCluster(
            n_workers=0, processes=False, protocol="tcp://", host="127.0.0.1", scheduler_port=0, dashboard_address=None
        ) as empty,
        pytest.raises(studies.ClusterError, match="has no workers"),
        studies.study_client(scheduler=empty.scheduler_address),
    ):
        pass


def test_progress_line_rate_and_time_left():
    import io

    from rfemb.cli._study import ProgressLine

    stream = io.StringIO()
    line = ProgressLine(quiet=False, stream=stream)
    line(250, 1000, 200, 4.0)  # 50 cases/s, 750 left: 15 s
    assert stream.getvalue() == "study: 250/1000 cases (25 %), 50.0 cases/s, 15 s left\n"
    line(300, 1000, 250, 5.0)  # within LOG_EVERY of the last line: not shown
    line(1000, 1000, 950, 19.0)  # the last one always
    assert stream.getvalue().splitlines()[-1] == "study: 1000/1000 cases (100 %), 50.0 cases/s, 0 s left"


# --------------------------------------------------------------------------- a cluster that changes under a study


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(*argv: str) -> subprocess.Popen:
    """A Dask scheduler or worker process of this interpreter, its output discarded."""
    return subprocess.Popen([sys.executable, "-m", *argv], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


@contextlib.contextmanager
def own_cluster():
    """A scheduler and one worker in processes of their own; yields (address, scheduler process)."""
    address = f"tcp://127.0.0.1:{_free_port()}"
    port = address.rsplit(":", 1)[1]
    scheduler = _start("distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", port, "--no-dashboard")
    worker = _start("distributed.cli.dask_worker", address, "--nthreads", "1", "--no-dashboard")
    try:
        with distributed.Client(address, timeout=60) as c:
            c.wait_for_workers(1, timeout=60)
        yield address, scheduler
    finally:
        for p in (worker, scheduler):
            p.kill()
            p.wait(timeout=30)


def test_a_scheduler_that_disappears_leaves_a_table_that_resume_completes(tmp_path):
    """The scheduler is killed once the first rows are in the table: the study stops with
    StudyInterrupted or ClusterError in bounded time, its rows kept; on a new cluster
    --resume completes the table, equal to one computed in this process."""
    study = studies.prepare_study(spec_of("braking.time=0.35:0.75:12", chunk=2))
    out = tmp_path / "t.csv"
    with own_cluster() as (address, scheduler), studies.study_client(scheduler=address, timeout=60) as client:

        def kill_scheduler(done, *progress):
            if done >= 2 and scheduler.poll() is None:
                scheduler.kill()

        started = time.monotonic()
        with pytest.raises((studies.StudyInterrupted, studies.ClusterError)):
            studies.run_study(study, out, client, on_progress=kill_scheduler)
        assert time.monotonic() - started < 120
    kept = studies.read_table(out).rows
    assert 2 <= len(kept) < study.spec.n_cases
    with own_cluster() as (address, _), studies.study_client(scheduler=address, timeout=60) as client:
        summary = studies.run_study(study, out, client, resume=True)
    assert summary.cases_reused == len(kept) and summary.n_ok == study.spec.n_cases
    assert studies.read_table(out).rows == serial_rows(study)


def test_a_worker_with_another_rfemb_computes_nothing(client, tmp_path, monkeypatch):
    """Every task checks its worker's rfemb version (a worker that joins after the start was
    not checked): here the study's version differs from every worker's, so no case is
    computed and the study stops with the worker named."""
    import rfemb.studies._run as run

    monkeypatch.setattr(run, "__version__", "0.0.0+other")
    study = studies.prepare_study(spec_of("braking.time=0.40:0.50:4", chunk=2))
    out = tmp_path / "t.csv"
    with pytest.raises(studies.StudyInterrupted, match=r"runs rfemb .* this study needs rfemb 0.0.0\+other"):
        studies.run_study(study, out, client)
    assert studies.read_table(out).rows == []
