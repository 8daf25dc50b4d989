"""`rfemb check MODEL`: validate a model file and summarise what it describes, or print a shipped one."""

from __future__ import annotations

import json

from rfemb.analysis import Scenario
from rfemb.io import shipped_models
from rfemb.io._modelfile import resolve_source

from ._common import add_model_arguments, scenario_of


def register(sub) -> None:
    """Add the `check` subcommand to the subparsers `sub`."""
    p = sub.add_parser("check", help="validate a model file and summarise it (or --show a shipped one to copy)")
    add_model_arguments(p)
    p.add_argument("--show", action="store_true", help="print the model file itself (e.g. to copy a shipped one)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=run)


def summary(scenario: Scenario) -> dict:
    """What the scenario holds: counts, joints by role, drives, timing, provenance."""
    model = scenario.model
    system = scenario.system
    return {
        "name": scenario.name,
        "source": scenario.source,
        "model_sha256": scenario.source_sha256,
        "n_coordinates": model.n,
        "total_mass_kg": float(model.mass.sum()),
        "driven_joints": {model.names[j]: type(scenario.drives[j]).__name__ for j in system.driven},
        "free_joints": [model.names[j] for j in system.free],
        "frames": list(model.frames),
        "tip_frame": scenario.tip_frame,
        "residual_joints": [model.names[j] for j in scenario.residual_joints],
        "gripper": model.names[scenario.gripper_joint],
        "braking_time": scenario.braking_time,
        "t_brake": scenario.t_brake,
        "t_stop": scenario.t_stop,
        "t_end": scenario.t_end,
        "solver": scenario.solver,
    }


def run(args) -> int:
    """Run `rfemb check`; returns the exit status."""
    if args.show:
        path, _ = resolve_source(args.scenario)
        print(path.read_text(), end="")
        return 0
    info = summary(scenario_of(args))
    if args.json:
        print(json.dumps(info))
        return 0
    free = info["free_joints"]
    print(
        f"{info['source']}: valid model {info['name']!r}, {info['n_coordinates']} coordinates, "
        f"{info['total_mass_kg']:.4g} kg, sha256 {info['model_sha256'][:12]}…"
    )
    print(f"driven: {', '.join(f'{k} ({v})' for k, v in info['driven_joints'].items()) or 'none'}")
    print(f"free: {len(free)} joints ({', '.join(free[:4])}{', ...' if len(free) > 4 else ''})")
    braking = "no braking drives" if info["braking_time"] is None else f"braking {info['braking_time']:g} s"
    print(
        f"{braking}; drives {info['t_brake']:.6g}–{info['t_stop']:.6g} s, simulated to {info['t_end']:.6g} s "
        f"with {info['solver']['method']}; tip frame {info['tip_frame']!r}"
    )
    if args.scenario in shipped_models():
        print(f"(a shipped model: `rfemb check {args.scenario} --show > my_model.toml` gives a copy to edit)")
    return 0
