"""Numbers and figures of docs/validation.md: the panda-strip logs replayed on the nominal and the identified
model, cross-validation, the orientation dependence of f1 and overlays.

    python docs/validation/make_validation.py LOGS_DIR [--out docs/validation]

LOGS_DIR holds the public panda-strip logs (Mamedov et al., ICRA 2023, arXiv 2210.00578, their
`beam_handling` repository, log/param_estimation_ICRA/*.csv.xz). Writes validation.json and the PNG figures.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

from rfemb.io import load_scenario, read_robot_log
from rfemb.io._tomlout import toml_text
from rfemb.validation import band_passed, fit_measurement, identify, metric_stop, replay, torque_residual
from rfemb.validation._identify import fitted_document


def orientation(name: str) -> str:
    return next(o for o in ("Xdown", "Xup", "Z") if f"_{o}_" in name)


def fitted(scenario, logs, folder: Path, name: str):
    """(Identified, the fitted scenario) from `logs`."""
    found = identify(scenario, logs)
    path = folder / f"{name}.toml"
    path.write_text(toml_text(fitted_document(scenario, found, Path.cwd())))
    return found, load_scenario(path)


def replayed(scenario, logs, signal="commanded") -> dict:
    out = {}
    for log in logs:
        r = replay(scenario, log, signal=signal)
        m, p = r.residuals()
        sensors = torque_residual(log.t, log.tau_J, r.t_stop)
        raw = torque_residual(log.t, r.torques, r.t_stop)
        out[log.name] = {
            "measured": [m.residual, m.frequency, m.joint],
            "predicted_unfiltered": [raw.residual, raw.frequency, raw.joint],
            "measured_tau_J": [sensors.residual, sensors.frequency, sensors.joint],
            "predicted": [p.residual, p.frequency, p.joint],
            "fit": r.fit(),
            "wall": r.wall_time,
            "replay": r,
        }
    return out


def spearman(a, b) -> float:
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    return float(np.corrcoef(ra, rb)[0, 1])


def directions(logs) -> dict:
    """Cosine between the measured and the predicted pattern of ringing joint torques after each impulse test,
    for the strip along each direction of its mount (and thin axis): principal direction of the band-passed
    torques (measured: after the strike; predicted: the free response to a small deflection of every SDE)."""
    from rfemb.dynamics import PartitionedSystem, initial_equilibrium
    from rfemb.integrate import simulate
    from rfemb.validation import metric_stop
    from rfemb.validation._replay import beam_only, robot_joints

    beam = load_scenario("panda-strip").parameters["model"]["beams"][0]
    x, y = -np.array(beam["axis"]), np.array(beam["bending_axis"])  # the mount's x and y at q = 0
    z = np.cross(x, y)
    cases = {"-x, thin z": (-x, y), "+x, thin z": (x, y), "-y, thin z": (-y, x), "+y, thin z": (y, x)}
    cases |= {"-x, thin y": (-x, z), "-x of panda_link8, thin z": (np.array([-1.0, 0, 0]), np.array([0, 1.0, 0]))}
    out = {}
    for log in logs:
        _, meas = band_passed(log.t, log.tau_ext, metric_stop(log))
        v = np.linalg.svd(meas, full_matrices=False)[2][0]
        row = {}
        for name, (axis, bend) in cases.items():
            pose = {f"drives[{j + 1}].value": float(log.q_d[0, j]) for j in range(log.joints)}
            sc = load_scenario(
                "panda-strip", pose | {"beams[0].axis": axis.tolist(), "beams[0].bending_axis": bend.tolist()}
            )
            model = beam_only(sc, robot_joints(sc.model, sc.drives, log.joints))
            q0 = initial_equilibrium(PartitionedSystem(model, sc.drives), 0.0) + 0.002
            result = simulate(model, sc.drives, 6.0, q_free0=q0)
            torques = result.driving_torques[:, : log.joints]
            u = np.linalg.svd(band_passed(result.t, torques, 0.0)[1], full_matrices=False)[2][0]
            row[name] = float(abs(u @ v))
        out[log.name] = row
    return out


def sensors(logs) -> dict:
    """tau_ext_hat_filtered against the joint torque sensors' tau_J after each stop, on the most excited joint:
    the lag (s) that best aligns them (cross-correlation of the band-passed torques) and the RMS ratio; the
    measurement model (first-order low-pass and gain) fitted to each log, to the impulse tests, to the motions
    and to all."""
    out = {}
    groups = {"all": logs, "impulse": [g for g in logs if g.t_stop is None], "motions": [g for g in logs if g.t_stop]}
    fits = {name: _measurement_record(fit_measurement(group)) for name, group in groups.items()}
    for log in logs:
        _, ext = band_passed(log.t, log.tau_ext, metric_stop(log))
        _, raw = band_passed(log.t, log.tau_J, metric_stop(log))
        j = int(np.argmax((ext**2).mean(axis=0)))
        lags = np.arange(0, 150)
        score = [np.dot(raw[: raw.shape[0] - k, j], ext[k:, j]) for k in lags]
        out[log.name] = {
            "joint": j + 1,
            "lag_s": 1e-3 * float(lags[int(np.argmax(score))]),
            "rms_ratio": float(np.sqrt((ext[:, j] ** 2).mean() / (raw[:, j] ** 2).mean())),
            "fitted": _measurement_record(fit_measurement([log])),
        }
    return {"logs": out, "fits": fits}


def _measurement_record(found) -> dict:
    return {
        "time_constant_s": found.time_constant,
        "time_constant_ci": found.time_constant_ci,
        "gain": found.gain,
        "gain_ci": found.gain_ci,
        "fit": found.fit,
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("logs", type=Path)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent)
    parser.add_argument("--directions", action="store_true", help="only the strip's direction from the impulse tests")
    parser.add_argument("--sensors", action="store_true", help="only tau_ext_hat_filtered against tau_J")
    parser.add_argument(
        "--per-log", action="store_true", help="only the stiffness and damping fitted to each log alone"
    )
    args = parser.parse_args()
    warnings.simplefilter("ignore", RuntimeWarning)
    logs = [read_robot_log(p) for p in sorted(args.logs.glob("*.csv.xz"))]
    if args.directions:
        impulses = [log for log in logs if log.t_stop is None and log.name.endswith("_1")]
        (args.out / "directions.json").write_text(json.dumps(directions(impulses), indent=1))
        return
    if args.sensors:
        (args.out / "sensors.json").write_text(json.dumps(sensors(logs), indent=1))
        return
    if args.per_log:
        nominal = load_scenario("panda-strip")
        per_log = {}
        for log in logs:
            found = identify(nominal, [log])
            f, zeta = found.frequencies[log.name]
            per_log[log.name] = {
                "scale": found.stiffness_scale,
                "zeta": found.damping_ratio,
                "f_hz": f,
                "fit": found.fit,
            }
        (args.out / "per_log.json").write_text(json.dumps(per_log, indent=1))
        return
    motions = [log for log in logs if log.t_stop is not None]
    nominal = load_scenario("panda-strip")
    tmp = args.out / "_fitted"
    tmp.mkdir(exist_ok=True)
    start = time.perf_counter()
    all_fit, identified = fitted(nominal, logs, tmp, "all")
    fits = {"all": all_fit}
    fit_time = time.perf_counter() - start
    runs = {"nominal": replayed(nominal, motions), "identified": replayed(identified, motions)}
    # cross-validation: fit on the impulse tests, or on one orientation, predict the other runs
    impulse = [log for log in logs if log.t_stop is None]
    fits["impulse"], on_impulse = fitted(nominal, impulse, tmp, "impulse")
    runs["impulse-fit"] = replayed(on_impulse, motions)
    z = [log for log in logs if orientation(log.name) == "Z"]
    fits["Z"], on_z = fitted(nominal, z, tmp, "Z")
    runs["Z-fit"] = replayed(on_z, [log for log in motions if orientation(log.name) != "Z"])
    # the other signal: measured positions as drives
    sample = [log for log in motions if log.name.endswith("_1") and "_15cm_" in log.name]
    runs["identified-measured-q"] = replayed(identified, sample, signal="measured")
    # f1 of each model in each orientation (the impulse poses), from the fit's linearisation
    f1 = {key: {} for key in ("measured", "nominal", "identified")}
    for log in logs:
        f1["measured"].setdefault(orientation(log.name), []).append(
            runs["nominal"][log.name]["measured"][1] if log.t_stop is not None else _impulse_f(log)
        )
    for key, scenario in (("nominal", nominal), ("identified", identified)):
        for name, f in _model_first_modes(scenario, impulse).items():
            f1[key][orientation(name)] = f
    _figures(args.out, runs, f1)
    numbers = {
        "fits": {k: _fit_record(v) for k, v in fits.items()},
        "identify_wall_s": fit_time,
        "runs": {
            k: {n: {kk: vv for kk, vv in r.items() if kk != "replay"} for n, r in v.items()} for k, v in runs.items()
        },
        "f1": f1,
        "spearman": {k: _spearman(v) for k, v in runs.items()},
    }
    (args.out / "validation.json").write_text(json.dumps(numbers, indent=1, default=float))


def _impulse_f(log) -> float:
    from rfemb.validation import metric_stop, torque_residual

    return torque_residual(log.t, log.tau_ext, metric_stop(log)).frequency


def _model_first_modes(scenario, logs) -> dict:
    from scipy.linalg import eigh

    from rfemb.validation._identify import _decay

    out = {}
    for log in logs:
        lin = _decay(scenario, log).linear
        w2 = eigh(lin.K_other + np.diag(lin.k_sde), lin.M, eigvals_only=True)
        out[log.name] = float(np.sqrt(w2[0]) / (2 * np.pi))  # undamped f1 at the impulse test's pose
    return out


def _fit_record(found) -> dict:
    return {
        "stiffness_scale": found.stiffness_scale,
        "stiffness_ci": found.stiffness_ci,
        "damping_ratio": found.damping_ratio,
        "damping_ci": found.damping_ci,
        "fit": found.fit,
        "logs": len(found.logs),
        "wall_s": found.wall_time,
        "measurement": _measurement_record(found.measurement),
    }


def _spearman(runs: dict) -> float | None:
    if len(runs) < 3:
        return None
    return spearman([r["measured"][0] for r in runs.values()], [r["predicted"][0] for r in runs.values()])


def _figures(out: Path, runs: dict, f1: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = ["ocp_Z_15cm_0.42s_1", "ocp_Xdown_15cm_0.35s_1", "ocp_Xup_15cm_0.35s_1", "ocp_Z_35cm_0.61s_1"]
    fig, axes = plt.subplots(len(names), 1, figsize=(9, 2.4 * len(names)), sharex=True)
    for ax, name in zip(axes, names):
        nom, ide = runs["nominal"][name]["replay"], runs["identified"][name]["replay"]
        t, meas = band_passed(nom.t, nom.measured, nom.t_stop)
        j = int(np.argmax((meas**2).mean(axis=0)))
        ax.plot(t - nom.t_stop, meas[:, j], "k", lw=1.2, label="measured")
        ax.plot(t - nom.t_stop, band_passed(nom.t, nom.predicted, nom.t_stop)[1][:, j], "C0", lw=0.9, label="nominal")
        ax.plot(
            t - nom.t_stop, band_passed(ide.t, ide.predicted, ide.t_stop)[1][:, j], "C3", lw=0.9, label="identified"
        )
        ax.set_ylabel(f"joint {j + 1}, N·m")
        ax.set_title(name, fontsize=9)
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1].set_xlabel("t - t_stop, s (band-passed 1.5-6 Hz)")
    fig.tight_layout()
    fig.savefig(out / "overlays.png", dpi=110)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    order = ["Xup", "Z", "Xdown"]
    for i, o in enumerate(order):
        values = f1["measured"][o]
        ax.plot(np.full(len(values), i) + np.linspace(-0.15, 0.15, len(values)), values, "ko", ms=4)
    ax.plot(range(3), [f1["nominal"][o] for o in order], "C0s-", label="nominal model")
    ax.plot(range(3), [f1["identified"][o] for o in order], "C3D-", label="identified model")
    ax.plot([], [], "ko", ms=4, label="measured (each run)")
    ax.set_xticks(range(3), ["pointing up (Xup)", "horizontal (Z)", "hanging (Xdown)"])
    ax.set_ylabel("f1, Hz")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "f1_orientation.png", dpi=110)


if __name__ == "__main__":
    main()
