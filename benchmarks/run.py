"""rfemb against its peers, measured in one run: ``python benchmarks/run.py [--quick]``.

Sections: (a) one M+F evaluation, rfemb vs Pinocchio crba+rnea, both from
Python; (b) one planar case, rfemb's default and general-stiff methods vs MuJoCo and
Exudyn at their largest steps within 1 % (``data/peers_planar.json``), errors against the
converged reference (``data/reference_planar.json``); (c) the 200-case planar sweep,
rfemb's batched sweep vs a MuJoCo loop, rfemb's worst error against the RK4 reference
(``data/reference_sweep_planar.json``); (d) the spatial case; (e) scaling with the number
of beam sections; (f) whole processes of ``rfemb simulate planar --json`` (first run with an
empty Numba cache, and cached) and of the other commands, against a whole MuJoCo process doing
the planar case (``mujoco_process.py``), the commands' ``wall_time_s`` (``optimize planar
--robust 10`` among them) and a start-up table by command (imports, Numba, SciPy's linear
algebra); (g) a 0.1 rad static-sag strip (the steel strip of ``tests/test_integrate_sag.py``: 20
sections, 10 s motion); (h) study throughput (a 2,000-case planar
grid on 2 workers) and the stiffness study. At its end the script prints issue 11's "against the
targets" table, each row's figure recorded by the section that measured it (:data:`MEASURED`).

Every timing is the median of repeated runs in this process (warm: compilation excluded
except in (f)); ratios are peer time / rfemb time. ``--quick`` shortens the MuJoCo sweep
loop to 20 cases (its total is then extrapolated, and says so) and skips the stiffness study
(minutes). Needs the ``bench`` extra (and the ``test`` extra: (g) imports the test's strip).
"""

from __future__ import annotations

import os

# One BLAS thread: the matrices here are small (≤ 163 × 163), and on a loaded machine OpenBLAS's worker threads
# spin-wait for a core and stall each call (set before NumPy is imported, which reads it once).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import json
import math
import pathlib
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import warnings

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(1, str(HERE.parent / "tests"))
import peers
import rfemb
from rfemb.analysis import (
    braking_sweep,
    residual_vibration,
)
from rfemb.dynamics import fast_mass_matrix_and_bias
from rfemb.dynamics._compiled import (
    kernel_model,
    make_workspace,
    mass_matrix_and_bias_into,
)
from rfemb.io import to_pinocchio
from rfemb.paper import planar, spatial
from rfemb.studies import summary_path

DATA = HERE / "data"
QUICK = "--quick" in sys.argv[1:]
MEASURED: dict[str, tuple[float, str]] = {}
"""Issue 11's targets as measured in this run: key -> (figure, how it reads), filled by the sections."""
TARGETS = {
    "mf_13": ("one M + F, 13 coordinates (public call) vs Pinocchio crba + rnea from Python", "≥ 3×", 3.0, True),
    "mf_21": ("one M + F, 21 coordinates (public call) vs Pinocchio crba + rnea from Python", "≥ 2×", 2.0, True),
    "fa_13": ("free accelerations, 13 coordinates (hybrid pass, one call) vs Pinocchio crba + rnea", "≥ 3×", 3.0, True),
    "fa_21": ("free accelerations, 21 coordinates (hybrid pass, one call) vs Pinocchio crba + rnea", "≥ 2×", 2.0, True),
    "remainder": ("one modal remainder evaluation, planar case", "≤ 3 µs", 3e-6, False),
    "simulate_vs_mujoco": ("`simulate planar --json` `wall_time_s` vs MuJoCo's 1 % setting", "≥ 50×", 50.0, True),
    "planar": ("planar case, simulation only, warm", "≤ 1 ms", 1e-3, False),
    "spatial": ("spatial case (21 coordinates), warm, with its residual", "≤ 5 ms", 5e-3, False),
    "sweep": ("200-case sweep, `sweep --num 200 --json` `wall_time_s`", "≤ 0.1 s", 0.1, False),
    "process": ("whole `rfemb simulate planar --json` process vs a whole MuJoCo process", "≥ 1×", 1.0, True),
    "sections_160": ("160 sections, one simulation", "≤ 50 ms", 50e-3, False),
    "growth": ("growth of one simulation with the sections (log-log fit)", "≤ m^1.2", 1.2, False),
    "modes": ("`modes planar --json` `wall_time_s`", "≤ 10 ms", 10e-3, False),
    "robust": ("`optimize planar --robust 10` `wall_time_s`", "≤ 0.5 s", 0.5, False),
    "study": ("study throughput (planar grid, 2 workers)", "≥ 3,000 cases/s", 3000.0, True),
    "stiffness": ("stiffness study, `stiffness-study --json` `wall_time_s`", "≤ 20 s", 20.0, False),
    "sag": ("0.1 rad static sag case (strip, 20 sections, 10 s motion)", "≤ 20 ms", 20e-3, False),
}
"""Issue 11's targets: its "What must work" items 1-2 (M + F, remainder), then its Targets table; key -> (what,
target as written, bound, True if the figure must reach the bound)."""


def median_time(fn, repeats: int = 7, inner: int = 1) -> float:
    """Median wall time (s) of `fn()` over `repeats` runs of `inner` calls each, per call."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(inner):
            fn()
        times.append((time.perf_counter() - start) / inner)
    return statistics.median(times)


def row(name: str, seconds: float, reference: float | None = None, error: float | None = None) -> str:
    """One table row: time, ratio to `reference` (peer / rfemb), error."""
    ratio = "" if reference is None else f"{seconds / reference:10.1f}×"
    err = "" if error is None else f"{error * 100:+9.4f} %"
    return f"| {name:<46} | {seconds * 1e3:12.4f} ms | {ratio:>11} | {err:>11} |"


def header(title: str) -> None:
    print(f"\n### {title}\n")
    print(f"| {'what':<46} | {'median':>15} | {'vs rfemb':>11} | {'error':>11} |")
    print(f"|{'-' * 48}|{'-' * 17}|{'-' * 13}|{'-' * 13}|")


def seconds_text(seconds: float) -> str:
    """`seconds` (s) as ms below 1 s, else s, three significant digits."""
    return f"{seconds * 1e3:.3g} ms" if seconds < 1 else f"{seconds:.3g} s"


def record(key: str, value: float, text: str | None = None) -> None:
    """Record the figure of target `key` (seconds unless `text` says how it reads) for :func:`print_targets`."""
    MEASURED[key] = (value, seconds_text(value) if text is None else text)


def print_targets() -> None:
    """Issue 11's "against the targets" table from the figures the sections recorded."""
    print("\n### Against the targets (issue 11)\n")
    print("| what | measured now | target | |")
    print("|---|---|---|---|")
    for key, (what, target, bound, at_least) in TARGETS.items():
        if key not in MEASURED:
            print(f"| {what} | not measured in this run | {target} | |")
            continue
        value, text = MEASURED[key]
        met = value >= bound if at_least else value <= bound
        factor = bound / value if at_least else value / bound
        off = "" if key == "growth" else f" ({factor:.3g}× off)"  # an exponent is compared, not scaled
        print(f"| {what} | {text} | {target} | {'met' if met else f'missed{off}'} |")


def quiet_simulate(scenario, **options):
    """`scenario.simulate(**options)` with its warnings silenced."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return scenario.simulate(**options)


def tip_range(scenario, **options) -> float:
    res = quiet_simulate(scenario, **options)
    return residual_vibration(res, scenario.window, frame=scenario.tip_frame, vertical=scenario.vertical).tip_range


# -- (a) ------------------------------------------------------------------------------------
def bench_mass_matrix() -> None:
    """Each timing is the fastest of 60 batches of 300 calls, the batches of all contenders interleaved (on a
    loaded machine the fastest batch is the one least disturbed; interleaving gives each the same load)."""
    import pinocchio as pin
    from numba import njit

    from rfemb.dynamics import PartitionedSystem, initial_equilibrium
    from rfemb.dynamics._articulated import ARTICULATED_COLUMNS, hybrid_accelerations
    from rfemb.integrate._remainder import make_remainder_workspace, modal_setup, remainder

    @njit
    def lean_in_compiled_loop(tree, q, qd, M, F, ws, calls):
        for _ in range(calls):
            mass_matrix_and_bias_into(tree.body, q, qd, M, F, ws.bodies)

    @njit
    def remainders(split, w, out, ws, calls):
        for k in range(calls):
            remainder(split, 0.3 + 1e-9 * k, 0.3, w, out, ws)

    def remainder_loop(sc):
        """The integrator's hot loop: one modal remainder evaluation at a deflected, moving state, t = 0.3 s."""
        system = PartitionedSystem(sc.model, sc.drives)
        q_f = initial_equilibrium(system, 0.0)
        setup = modal_setup(system, q_f)
        split = setup.split(system)
        nf = q_f.size
        z = np.concatenate([q_f + 1e-3 * rng.normal(size=nf), 0.1 * rng.normal(size=nf)])
        w = setup.Vinv @ z.astype(np.complex128)
        args = (split, w, np.empty_like(w), make_remainder_workspace(split))
        remainders(*args, 1)
        return lambda calls: remainders(*args, calls)

    def fastest(contenders: dict, batches: int = 60, calls: int = 300) -> dict:
        best = dict.fromkeys(contenders, np.inf)
        for _ in range(batches):
            for name, (fn, per_call) in contenders.items():
                start = time.perf_counter()
                if per_call:
                    for _ in range(calls):
                        fn()
                else:
                    fn(calls)
                best[name] = min(best[name], (time.perf_counter() - start) / calls)
        return best

    header("(a) one M + F evaluation (Pinocchio: crba + rnea), called from Python; fastest batch")
    rng = np.random.default_rng(0)
    targets = {13: 3.0, 21: 2.0}  # issue 11: Pinocchio / rfemb at 13 and 21 coordinates
    ratios = []
    for sc in (planar(), spatial()):
        model = sc.model
        n = model.n
        q, qd = rng.normal(size=n) * 0.1, rng.normal(size=n)
        pm, order = to_pinocchio(model)
        data = pm.createData()
        qp, vp, zero = q[order], qd[order], np.zeros(n)
        tree, ws = kernel_model(model).arrays(), make_workspace(n)
        M, F = np.empty((n, n)), np.empty(n)
        driven = np.zeros(n, dtype=np.int64)
        driven[list(sc.drives)] = 1
        qdd, load = np.where(driven == 1, rng.normal(size=n), 0.0), model.spring_damper_forces(q, qd)
        scratch = np.empty((n + 1, ARTICULATED_COLUMNS))
        hybrid_accelerations(tree.body, q, qd, qdd, load, driven, ws.bodies, scratch)
        lean_in_compiled_loop(tree, q, qd, M, F, ws, 1)
        fast_mass_matrix_and_bias(model, q, qd)
        t = fastest(
            {
                "pin": (lambda: (pin.crba(pm, data, qp), pin.rnea(pm, data, qp, vp, zero)), True),
                "public": (lambda: fast_mass_matrix_and_bias(model, q, qd), True),
                "public_out": (lambda: fast_mass_matrix_and_bias(model, q, qd, out=(M, F)), True),
                "into": (lambda: mass_matrix_and_bias_into(tree.body, q, qd, M, F, ws.bodies), True),
                "lean": (lambda calls: lean_in_compiled_loop(tree, q, qd, M, F, ws, calls), False),
                "remainder": (remainder_loop(sc), False),
                "hybrid": (lambda: hybrid_accelerations(tree.body, q, qd, qdd, load, driven, ws.bodies, scratch), True),
                "pin_aba": (lambda: pin.aba(pm, data, qp, vp, zero), True),
            }
        )
        t_numpy = median_time(lambda: rfemb.dynamics.mass_matrix_and_bias(model, q, qd), inner=200)
        print(row(f"Pinocchio crba + rnea, n = {n}", t["pin"]))
        print(row(f"rfemb fast_mass_matrix_and_bias, n = {n}", t["public"]))
        print(
            row(
                f"rfemb fast_mass_matrix_and_bias, out=(M, F), n = {n}",
                t["public_out"],
            )
        )
        print(row(f"rfemb kernel, scratch reused, n = {n}", t["into"]))
        print(row(f"rfemb kernel in compiled code (M, F only), n = {n}", t["lean"]))
        print(row(f"rfemb modal remainder evaluation, n = {n}", t["remainder"]))
        print(row(f"rfemb free accelerations, hybrid pass, one call, n = {n}", t["hybrid"]))
        print(row(f"Pinocchio aba (every joint free), n = {n}", t["pin_aba"]))
        print(row(f"rfemb NumPy reference (paper's tables), n = {n}", t_numpy))
        ratios.append((n, t["pin"] / t["public"], t["pin"] / t["public_out"], t["pin"] / t["into"]))
        record(
            f"fa_{n}",
            t["pin"] / t["hybrid"],
            f"{t['pin'] / t['hybrid']:.2f}× (Pinocchio's aba: {t['pin_aba'] * 1e6:.2f} µs)",
        )
        if n == 13:
            record("remainder", t["remainder"], f"{t['remainder'] * 1e6:.2f} µs")
    for n, public, filled, into in ratios:
        print(
            f"|   n = {n}: Pinocchio / rfemb public {public:.2f}×, filling given arrays {filled:.2f}×, / kernel "
            f"{into:.2f}× (target ≥ {targets.get(n, float('nan')):g}×) |"
        )
        record(f"mf_{n}", public, f"{public:.2f}× (filling given arrays {filled:.2f}×, kernel {into:.2f}×)")


# -- (b) ------------------------------------------------------------------------------------
def bench_planar_case(peer_steps: dict, references: dict) -> None:
    header("(b) one planar case, c = 1 (error against the RK4 reference)")
    for dtb in (0.509, 0.469):
        sc, ref = planar(dtb, 1.0), references[dtb]
        runs = {}
        for method in ("modal", "modal-radau"):
            tip_range(sc, method=method)
            runs[method] = (
                median_time(lambda m=method: tip_range(sc, method=m), repeats=5),
                tip_range(sc, method=method) / ref - 1,
            )
        base = runs["modal"][0]
        print(row(f"Δt_b = {dtb}: rfemb default (modal)", base, None, runs["modal"][1]))
        simulation = median_time(lambda s=sc: quiet_simulate(s), repeats=5)
        print(row(f"Δt_b = {dtb}: rfemb default (modal), simulation only", simulation))
        record("planar", max(simulation, MEASURED.get("planar", (0.0,))[0]))
        print(
            row(
                f"Δt_b = {dtb}: rfemb general stiff (modal-radau)", runs["modal-radau"][0], base, runs["modal-radau"][1]
            )
        )
        dt = peer_steps[dtb]["mujoco"]
        mj = [peers.simulate_mujoco(sc, dt) for _ in range(3)]
        print(
            row(
                f"Δt_b = {dtb}: MuJoCo implicitfast dt = {dt:g} s",
                statistics.median(r["wall_time"] for r in mj),
                base,
                mj[0]["tip_range"] / ref - 1,
            )
        )
        h = peer_steps[dtb]["exudyn"]
        ex = [peers.simulate_exudyn(sc, h) for _ in range(3)]
        print(
            row(
                f"Δt_b = {dtb}: Exudyn generalized-α h = {h:g} s",
                statistics.median(r["wall_time"] for r in ex),
                base,
                ex[0]["tip_range"] / ref - 1,
            )
        )


# -- (c) ------------------------------------------------------------------------------------
def bench_sweep(peer_steps: dict) -> None:
    header("(c) 200-case planar sweep, Δt_b 0.40-0.60 s, c = 1")
    path = DATA / "reference_sweep_planar.json"
    reference = json.loads(path.read_text()) if path.exists() else None
    times = np.linspace(0.40, 0.60, 200)
    sc = planar(damping=1.0)
    braking_sweep(sc, times[:3])
    t_rfemb = median_time(lambda: braking_sweep(sc, times), repeats=3)
    result = braking_sweep(sc, times)
    worst = None
    if reference is not None:
        ref = np.array(reference["residual_tip_range_mm"]) * 1e-3
        errors = result.tip_range / ref - 1
        worst = errors[np.argmax(np.abs(errors))]
    print(row("rfemb braking_sweep (batched), total", t_rfemb, None, worst))
    count = 20 if QUICK else times.size
    dt = min(peer_steps[0.509]["mujoco"], peer_steps[0.469]["mujoco"])
    start = time.perf_counter()
    for dtb in times[:count]:
        peers.simulate_mujoco(sc.with_braking(float(dtb)), dt)
    t_mj = (time.perf_counter() - start) * times.size / count
    note = f" (extrapolated from {count})" if count < times.size else ""
    print(row(f"MuJoCo loop, dt = {dt:g} s{note}", t_mj, t_rfemb))
    if worst is None:
        print("| reference data missing: run benchmarks/reference_sweep.py |")
    else:
        print(f"| rfemb worst |error| over all 200 cases: {abs(worst) * 100:.5f} % |")


# -- (d) ------------------------------------------------------------------------------------
def bench_spatial() -> None:
    header("(d) spatial case, c = 10, Δt_b = 2.0 s (error against modal-radau, h = 0.25 ms)")
    sc = spatial()
    ref = tip_range(sc, method="modal-radau", max_step=2.5e-4)
    tip_range(sc)
    t = median_time(lambda: tip_range(sc), repeats=5)
    print(row("rfemb default (modal)", t, None, tip_range(sc) / ref - 1))
    record("spatial", t)
    t_r = median_time(lambda: tip_range(sc, method="modal-radau"), repeats=3)
    print(row("rfemb general stiff (modal-radau, 2 ms)", t_r, t, tip_range(sc, method="modal-radau") / ref - 1))


# -- (e) ------------------------------------------------------------------------------------
def bench_scaling() -> None:
    header("(e) scaling with the number of beam sections (planar beam from physics)")
    sections = (10, 20, 40, 80, 160)
    rng = np.random.default_rng(1)
    mf, sim = [], []
    for m in sections:
        sc = planar(sections=m)
        n = sc.model.n
        q, qd = rng.normal(size=n) * 1e-3, rng.normal(size=n) * 1e-2
        fast_mass_matrix_and_bias(sc.model, q, qd)
        mf.append(median_time(lambda: fast_mass_matrix_and_bias(sc.model, q, qd), inner=200))
        tip_range(sc)
        sim.append(median_time(lambda: tip_range(sc), repeats=3))
        print(row(f"{m} sections (n = {n}): one M + F", mf[-1]))
        print(row(f"{m} sections (n = {n}): one simulation (modal)", sim[-1]))
    x = np.log(np.array(sections, dtype=float))
    growth = np.polyfit(x, np.log(sim), 1)[0]
    print(f"| fitted growth: M + F ∝ m^{np.polyfit(x, np.log(mf), 1)[0]:.2f}, simulation ∝ m^{growth:.2f} |")
    record("sections_160", sim[-1])
    record("growth", growth, f"m^{growth:.2f} (fit over {', '.join(map(str, sections))} sections)")


# -- (f) ------------------------------------------------------------------------------------
CLI_COMMANDS = {
    "simulate planar --json": ["simulate", "planar", "--json"],
    "modes planar --json": ["modes", "planar", "--json"],
    "sweep planar --num 200 --json": ["sweep", "planar", "--from", "0.4", "--to", "0.6", "--num", "200", "--json"],
    "check planar --json": ["check", "planar", "--json"],
    "export planar --mjcf": ["export", "planar", "--mjcf", "{tmp}/planar_export.xml"],
    "optimize planar --robust 10 --json": ["optimize", "planar", "--robust", "10", "--json"],
    "--help": ["--help"],
}
"""The commands whose whole processes (f) times, by label."""

HEAVY_IMPORTS = ("numba", "scipy.linalg")
"""Modules whose import (f)'s start-up table reports per command: Numba, and SciPy's linear algebra."""


def bench_cli() -> None:
    """(f) Whole processes, first run (empty Numba cache) and cached, against a whole MuJoCo process doing the
    planar case at its 1 % step (``mujoco_process.py``), and the commands' own ``wall_time_s``."""
    import mujoco_process

    header("(f) whole processes: `rfemb ...` against a whole MuJoCo process (planar case)")
    exe = str(pathlib.Path(sys.executable).with_name("rfemb"))
    dt = json.loads((DATA / "peers_planar.json").read_text())["cases"][0]["mujoco"]["step"]
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=str(pathlib.Path(tmp) / "numba"))
        env.pop("PYTHONDONTWRITEBYTECODE", None)  # as installed: an installed package has its bytecode compiled
        mujoco_process.prepare(pathlib.Path(tmp), planar(0.509, 1.0), dt)
        peer = [sys.executable, str(HERE / "mujoco_process.py"), tmp]
        first = _timed_run([exe, *CLI_COMMANDS["simulate planar --json"]], env)[0]
        runs = {
            label: [_timed_run([exe, *(a.format(tmp=tmp) for a in cmd)], env) for _ in range(3)]
            for label, cmd in CLI_COMMANDS.items()
        }
        mj = [_timed_run(peer, env) for _ in range(3)]
        imports = {
            label: _imports(
                [sys.executable, "-X", "importtime", "-m", "rfemb.cli", *(a.format(tmp=tmp) for a in cmd)], env
            )
            for label, cmd in CLI_COMMANDS.items()
        }
    cached = {label: statistics.median(r[0] for r in rs) for label, rs in runs.items()}
    cpu = {label: statistics.median(r[2] for r in rs) for label, rs in runs.items()}
    wall = {label: statistics.median(r[1].get("wall_time_s", math.nan) for r in rs) for label, rs in runs.items()}
    print(row("simulate planar --json, first run (compiles)", first))
    for label, seconds in cached.items():
        print(row(f"{label}, cached", seconds))
        print(row(f"{label}, cached, CPU", cpu[label]))
    sim = "simulate planar --json"
    print(row(f"whole MuJoCo process, dt = {dt:g} s", statistics.median(r[0] for r in mj), cached[sim]))
    print(row(f"whole MuJoCo process, dt = {dt:g} s, CPU", statistics.median(r[2] for r in mj), cpu[sim]))
    sim_mj = statistics.median(peers.simulate_mujoco(planar(0.509, 1.0), dt)["wall_time"] for _ in range(3))
    print(row("simulate planar --json: wall_time_s", wall["simulate planar --json"]))
    print(row(f"MuJoCo simulation alone, dt = {dt:g} s", sim_mj, wall["simulate planar --json"]))
    print(row("modes planar --json: wall_time_s", wall["modes planar --json"]))
    print(row("sweep planar --num 200 --json: wall_time_s", wall["sweep planar --num 200 --json"]))
    print(row("optimize planar --robust 10 --json: wall_time_s", wall["optimize planar --robust 10 --json"]))
    mj_process = statistics.median(r[0] for r in mj)
    mj_cpu = statistics.median(r[2] for r in mj)
    _print_startup(cached, cpu, wall, imports, (mj_process, mj_cpu))
    record("simulate_vs_mujoco", sim_mj / wall[sim], f"{sim_mj / wall[sim]:.3g}×")
    record(
        "process",
        mj_process / cached[sim],
        f"{mj_process / cached[sim]:.3g}× ({seconds_text(cached[sim])}; in CPU time {mj_cpu / cpu[sim]:.3g}×)",
    )
    record("modes", wall["modes planar --json"])
    record("sweep", wall["sweep planar --num 200 --json"])
    record("robust", wall["optimize planar --robust 10 --json"])


def _imports(cmd, env, repeats: int = 3) -> tuple[float, dict]:
    """(s spent importing, {module of :data:`HEAVY_IMPORTS`: s, or None if not imported}), medians over `repeats`
    whole processes `cmd` run under ``python -X importtime`` (whose own bookkeeping adds a little)."""
    runs = []
    for _ in range(repeats):
        stderr = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stderr
        total, heavy = 0.0, dict.fromkeys(HEAVY_IMPORTS)
        for line in stderr.splitlines():
            if not line.startswith("import time:") or "cumulative" in line:
                continue
            _, cumulative, name = line[len("import time:") :].split("|")
            if not name[1:].startswith(" "):  # a top-level import (nested ones are indented)
                total += int(cumulative) * 1e-6
            if name.strip() in heavy:
                heavy[name.strip()] = int(cumulative) * 1e-6
        runs.append((total, heavy))
    heavy = {m: None if runs[0][1][m] is None else statistics.median(r[1][m] for r in runs) for m in HEAVY_IMPORTS}
    return statistics.median(r[0] for r in runs), heavy


def _print_startup(cached: dict, cpu: dict, wall: dict, imports: dict, mj_process: tuple[float, float]) -> None:
    """(f)'s start-up table: per command, its whole process (cached kernels; wall and CPU time), the time its imports
    take, which heavy modules it imports, and what is left besides its own ``wall_time_s`` (the interpreter, Numba's
    set-up, loading the cached kernels; the difference of medians from separate runs, so noisy under load)."""
    print("\n#### Start-up by command (whole process with cached kernels; imports from `python -X importtime`)\n")
    print("| command | whole process | CPU | imports | Numba | SciPy linalg | wall_time_s | rest (kernels, ...) |")
    print("|---|---|---|---|---|---|---|---|")
    for label, seconds in cached.items():
        total, heavy = imports[label]
        own = wall[label]
        rest = seconds - total - (0.0 if math.isnan(own) else own)
        shown = [("no" if heavy[m] is None else seconds_text(heavy[m])) for m in HEAVY_IMPORTS]
        own_text = "" if math.isnan(own) else seconds_text(own)
        print(
            f"| `rfemb {label}` | {seconds_text(seconds)} | {seconds_text(cpu[label])} | {seconds_text(total)} | "
            f"{' | '.join(shown)} | {own_text} | {seconds_text(rest)} |"
        )
    print(
        f"| whole MuJoCo process (import, build, simulate, residual) | {seconds_text(mj_process[0])} | "
        f"{seconds_text(mj_process[1])} | | | | | |"
    )


def _timed_run(cmd, env) -> tuple[float, dict, float]:
    """(wall s, the JSON object it printed or {}, CPU s: user + system) of one whole process `cmd`."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    seconds = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    try:
        return seconds, json.loads(out), cpu
    except json.JSONDecodeError:
        return seconds, {}, cpu


# -- (g) ------------------------------------------------------------------------------------
def bench_sag() -> None:
    """The steel strip of ``tests/test_integrate_sag.py`` (imported, not copied: 0.52 × 0.08 × 0.001 m, 20 sections,
    0.108 rad static sag at its tip), its 10 s motion and residual window, on the fast path (``fallback="raise"``).
    Not the shipped ``panda-strip`` model: that one locks the robot (its motion comes from a log)."""
    from rfemb.integrate import simulate
    from test_integrate_sag import STRIP_DRIVES, STRIP_WINDOW, strip

    header("(g) 0.1 rad static sag: steel strip, 20 sections, 10 s motion (fast path only)")
    model = strip()

    def case() -> float:
        res = simulate(model, STRIP_DRIVES, STRIP_WINDOW[1], fallback="raise")
        return residual_vibration(res, STRIP_WINDOW, frame="tip", vertical=1).tip_range

    case()
    t_sim = median_time(lambda: simulate(model, STRIP_DRIVES, STRIP_WINDOW[1], fallback="raise"), repeats=5)
    t_case = median_time(case, repeats=5)
    print(row("rfemb default (modal), simulation only", t_sim))
    print(row("rfemb default (modal), simulation + residual", t_case))
    record("sag", t_case, f"{seconds_text(t_case)} with its residual ({seconds_text(t_sim)} simulation only)")


# -- (h) ------------------------------------------------------------------------------------
STUDY_SPEC = """model = "planar"
[parameters]
"braking.time" = { start = 0.30, stop = 0.80, num = 200 }
"beams[0].damping.per_sde" = [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5]
[settings]
metrics = ["residual_tip_range_mm"]
"""
"""(h)'s study: 200 braking lengths × 10 dampings = 2,000 planar cases."""


def bench_studies() -> None:
    """(h) `rfemb study` of :data:`STUDY_SPEC` on 2 local workers (its summary's cases/s: compute time only) and the
    stiffness study's ``wall_time_s`` (not with ``--quick``: minutes)."""
    header("(h) studies: `rfemb study` (2,000 planar cases, 2 workers) and `rfemb stiffness-study`")
    exe = str(pathlib.Path(sys.executable).with_name("rfemb"))
    with tempfile.TemporaryDirectory() as tmp:
        spec, table = pathlib.Path(tmp) / "study.toml", pathlib.Path(tmp) / "study.csv"
        spec.write_text(STUDY_SPEC)
        seconds = _timed_run([exe, "study", str(spec), "--out", str(table), "--workers", "2", "--quiet"], os.environ)[0]
        summary = json.loads(summary_path(table).read_text())
    rate = summary["cases_per_s"]
    print(row(f"study, {summary['n_cases']} cases, compute time ({rate:.0f} cases/s)", summary["compute_time_s"]))
    print(row("study, whole command", seconds))
    record("study", rate, f"{rate:,.0f} cases/s ({summary['n_cases']:,} cases, whole command {seconds:.1f} s)")
    if QUICK:
        print("| stiffness study: not run with --quick |")
        return
    try:
        wall = _timed_run([exe, "stiffness-study", "--json"], os.environ)[1]["wall_time_s"]
    except subprocess.CalledProcessError as err:  # reported, and the targets table still printed
        last = (err.stderr or "").strip().splitlines()[-1:] or ["no message"]
        print(f"| stiffness-study failed (exit {err.returncode}): {last[0]} |")
        return
    print(row("stiffness-study --json: wall_time_s", wall))
    record("stiffness", wall)


def main() -> None:
    peer_data = json.loads((DATA / "peers_planar.json").read_text())
    steps = {
        c["braking_time"]: {"mujoco": c["mujoco"]["step"], "exudyn": c["exudyn"]["step"]} for c in peer_data["cases"]
    }
    references = {c["braking_time"]: c["reference_mm"] * 1e-3 for c in peer_data["cases"]}
    print(f"rfemb {rfemb.__version__}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    bench_mass_matrix()
    bench_planar_case(steps, references)
    bench_sweep(steps)
    bench_spatial()
    bench_scaling()
    bench_cli()
    bench_sag()
    bench_studies()
    print_targets()


if __name__ == "__main__":
    main()
