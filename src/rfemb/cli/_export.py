"""`rfemb export SCENARIO --mjcf FILE.xml`: the scenario's model as a MuJoCo MJCF file (:mod:`rfemb.io._mjcf`)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from rfemb.dynamics import PartitionedSystem, initial_equilibrium
from rfemb.io import write_mjcf

from ._common import add_model_arguments, check_output, scenario_of


def register(sub) -> None:
    """Add the `export` subcommand to the subparsers `sub`."""
    p = sub.add_parser("export", help="write a scenario's model as a MuJoCo MJCF file")
    add_model_arguments(p, braking=False)
    p.add_argument(
        "--mjcf",
        type=Path,
        required=True,
        metavar="FILE.xml",
        help="MJCF file to write: bodies, hinge/slide joints with the spring-dampers, inertias, "
        "a site per frame, a PD actuator per driven joint, keyframe 'initial'",
    )
    p.set_defaults(run=run)


def _initial_state(system: PartitionedSystem) -> tuple[np.ndarray, np.ndarray]:
    """Full q, q' (n,) at t = 0: the drives' pose and speed, the SDEs at rfemb's initial equilibrium."""
    q, qd, _ = system.full_state(0.0, initial_equilibrium(system), np.zeros(system.free.size), 1e-12)
    return q, qd


def _summary(text: str) -> str:
    """What the MJCF document holds, as counts."""
    root = ET.fromstring(text)
    timestep = float(root.find("option").get("timestep"))
    joints = [j.get("type") for j in root.iter("joint")]
    sites = [s.get("name") for s in root.iter("site")]
    return (
        f"{sum(1 for _ in root.iter('body'))} bodies, {len(joints)} joints ({joints.count('hinge')} hinge, "
        f"{joints.count('slide')} slide), {len(sites)} site{'s' * (len(sites) != 1)} ({', '.join(sites)}), "
        f"{sum(1 for _ in root.iter('general'))} actuators, timestep {timestep:.3g} s"
    )


def run(args) -> int:
    """Run `rfemb export`; returns the exit status."""
    check_output("--mjcf", args.mjcf)
    scenario = scenario_of(args)
    system = scenario.system
    text = write_mjcf(
        scenario.model, args.mjcf, name=scenario.name, driven=system.driven, initial=_initial_state(system)
    )
    print(
        f"wrote {args.mjcf}: {scenario.name} (c = {scenario.damping:g} N·m·s/rad) in MuJoCo MJCF, "
        f"{_summary(text)}, keyframe 'initial'"
    )
    return 0
