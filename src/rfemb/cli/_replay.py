"""`rfemb replay MODEL LOG...`: the beam under logged robot motions; predicted against measured joint torques."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

from rfemb._errors import ModelError
from rfemb.io import read_robot_log
from rfemb.io._robotlog import SIGNALS
from rfemb.validation import Replay, replay, torque_residual
from rfemb.validation._prediction_file import write_prediction

from ._common import add_model_arguments, output_directory, scenario_of


def register(sub) -> None:
    """Add the `replay` subcommand to the subparsers `sub`."""
    p = sub.add_parser("replay", help="replay robot logs on a model: predicted against measured external torques")
    add_model_arguments(p, braking=False)
    p.add_argument("logs", nargs="+", type=Path, metavar="LOG", help="robot log (.csv, .csv.xz, .csv.gz)")
    p.add_argument("--out-dir", type=Path, metavar="DIR", help="write DIR/<log name>.pred.csv for every log")
    p.add_argument(
        "--signal",
        choices=SIGNALS,
        default="commanded",
        help="the logged positions the robot follows (default commanded)",
    )
    p.add_argument(
        "--linear-tail",
        action="store_true",
        help="after the stop, the exact solution linearised about the final equilibrium (about twice as fast; "
        "docs/validation.md gives the difference)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=run)


def summary(result: Replay) -> dict:
    """The JSON record of one replayed log: the metric of the measured (tau_ext_hat_filtered) and predicted
    torques (as the log's signal sees them: the model's [measurement]), of the predicted torques unfiltered,
    of the joint torque sensors' tau_J (docs/validation.md), the fit, timings. A log too short for the
    metric's window has null metrics and a `note` saying why."""
    seen = result.measurement
    record = {
        "log": result.log.name,
        "t_stop": result.t_stop,
        "measurement": {"filter_time_constant_s": seen.time_constant, "filter_gain": seen.gain},
        "wall_time_s": result.wall_time,
    }
    keys = ("measured", "predicted", "predicted_unfiltered", "measured_tau_J", "fit_nrmse")
    try:
        measured, predicted = result.residuals()
        unfiltered = torque_residual(result.t, result.torques, result.t_stop)
        sensors = torque_residual(result.t, result.log.tau_J, result.t_stop)
        fit = result.fit()
    except ModelError as err:
        return record | dict.fromkeys(keys) | {"note": str(err)}
    return record | {
        "measured": _metric(measured),
        "predicted": _metric(predicted),
        "predicted_unfiltered": _metric(unfiltered),
        "measured_tau_J": _metric(sensors),
        "fit_nrmse": fit,
    }


def _metric(value) -> dict:
    return {
        "residual_Nm": value.residual,
        "frequency_hz": None if math.isnan(value.frequency) else value.frequency,
        "joint": value.joint + 1,
        "rms_Nm": value.rms.tolist(),
    }


def run(args) -> int:
    out = None if args.out_dir is None else output_directory(args.out_dir, flag="--out-dir")
    scenario = scenario_of(args)
    records = []
    for path in args.logs:
        log = read_robot_log(path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            result = replay(scenario, log, signal=args.signal, tail="linear" if args.linear_tail else "modal")
        written = None if out is None else write_prediction(result, out / f"{log.name}.pred.csv")
        record = summary(result) | ({} if written is None else {"prediction_file": str(written)})
        records.append(record)
        if not args.json:
            _print(record)
    if args.json:
        print(json.dumps({"model": scenario.source, "signal": args.signal, "logs": records}, indent=2))
    return 0


def _print(record: dict) -> None:
    m, p = record["measured"], record["predicted"]
    if m is None:
        print(f"{record['log']}: no metric ({record['note']}) ({record['wall_time_s']:.2f} s)")
        return
    print(
        f"{record['log']}: residual {1e3 * m['residual_Nm']:.0f} mN·m measured, {1e3 * p['residual_Nm']:.0f} predicted;"
        f" f {_hz(m['frequency_hz'])} measured, {_hz(p['frequency_hz'])} predicted; fit {_fit(record['fit_nrmse'])}"
        f" ({record['wall_time_s']:.2f} s)"
    )


def _fit(value) -> str:
    return "none (no torques measured)" if value is None else f"{value:.2f}"


def _hz(value) -> str:
    return "none" if value is None else f"{value:.3f} Hz"
