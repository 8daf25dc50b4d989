"""`rfemb identify MODEL LOG... --out FITTED.toml`: the beam's stiffness and damping fitted to logged torques."""

from __future__ import annotations

import json
from pathlib import Path

from rfemb.io import atomic_write, read_robot_log
from rfemb.io._modelfile import resolve_source
from rfemb.io._tomlout import toml_text
from rfemb.validation import Identified, identify
from rfemb.validation._identify import fitted_document

from ._common import add_model_arguments, check_output, scenario_of


def register(sub) -> None:
    """Add the `identify` subcommand to the subparsers `sub`."""
    p = sub.add_parser("identify", help="fit the beam's stiffness scale and damping to robot logs' torques")
    add_model_arguments(p, braking=False)
    p.add_argument("logs", nargs="+", type=Path, metavar="LOG", help="robot log (.csv, .csv.xz, .csv.gz)")
    p.add_argument("--out", type=Path, required=True, metavar="FITTED.toml", help="the model file with the fitted beam")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=run)


def summary(result: Identified, out: Path) -> dict:
    """The JSON record of a fit."""
    return {
        "stiffness_scale": result.stiffness_scale,
        "stiffness_scale_ci95": result.stiffness_ci,
        "first_mode_damping_ratio": result.damping_ratio,
        "first_mode_damping_ratio_ci95": result.damping_ci,
        "fit_nrmse": result.fit,
        "measurement": {
            "filter_time_constant_s": result.measurement.time_constant,
            "filter_time_constant_ci95": result.measurement.time_constant_ci,
            "filter_gain": result.measurement.gain,
            "filter_gain_ci95": result.measurement.gain_ci,
            "fit_nrmse": result.measurement.fit,
        },
        "first_mode": {name: {"frequency_hz": f, "damping_ratio": z} for name, (f, z) in result.frequencies.items()},
        "evaluations": result.evaluations,
        "wall_time_s": result.wall_time,
        "model_file": str(out),
    }


def run(args) -> int:
    check_output("--out", args.out)
    scenario = scenario_of(args)
    logs = [read_robot_log(path) for path in args.logs]
    result = identify(scenario, logs)
    folder = resolve_source(args.scenario)[0].parent
    header = (
        f"{scenario.name} with its beam identified by `rfemb identify` from {len(logs)} logs "
        f"({', '.join(result.logs[:4])}{', ...' if len(logs) > 4 else ''}):\n"
        f"stiffness scale {result.stiffness_scale:.5f} ± {result.stiffness_ci:.5f}, first-mode damping ratio "
        f"{result.damping_ratio:.5f} ± {result.damping_ci:.5f} (95 %), normalised RMS residual {result.fit:.3f};\n"
        f"the logged tau_ext against tau_J: filter time constant {1e3 * result.measurement.time_constant:.2f} ms, "
        f"gain {result.measurement.gain:.4f}."
    )
    text = toml_text(fitted_document(scenario, result, folder), header)
    with atomic_write(args.out) as fh:
        fh.write(text)
    record = summary(result, args.out)
    if args.json:
        print(json.dumps(record, indent=2))
    else:
        print(
            f"stiffness scale {result.stiffness_scale:.4f} ± {result.stiffness_ci:.4f}, "
            f"ζ₁ {result.damping_ratio:.4f} ± {result.damping_ci:.4f} (95 %); residual {result.fit:.3f}; "
            f"measurement filter {1e3 * result.measurement.time_constant:.1f} ms, gain {result.measurement.gain:.3f}; "
            f"wrote {args.out} ({result.wall_time:.1f} s)"
        )
    return 0
