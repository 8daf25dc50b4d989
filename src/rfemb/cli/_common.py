"""Shared pieces of the command line: one-line errors, number parsing, the MODEL argument."""

from __future__ import annotations

import argparse
import math
import os
import tomllib
from pathlib import Path

from rfemb.analysis import Scenario
from rfemb.io import load_scenario, shipped_models

__all__ = [
    "InputError",
    "Parser",
    "add_model_arguments",
    "check_output",
    "finite",
    "model_overrides",
    "output_directory",
    "plot_formats",
    "positive_int",
    "require_braking",
    "scenario_of",
]


class InputError(Exception):
    """Bad command-line input; the message is printed as one line."""


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        raise InputError(message)


def finite(kind: str):
    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{kind} must be a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{kind} must be finite, got {text!r}")
        return value

    return convert


def positive_int(kind: str):
    def convert(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{kind} must be an integer, got {text!r}") from None
        if value < 1:
            raise argparse.ArgumentTypeError(f"{kind} must be ≥ 1, got {value}")
        return value

    return convert


def check_output(flag: str, path: Path | None) -> None:
    """InputError unless `path` is None or a file name in an existing directory."""
    if path is not None and path.is_dir():
        raise InputError(f"{flag}: {str(path)!r} is a directory; expected a file name")
    if path is not None and path.parent != Path("") and not path.parent.is_dir():
        raise InputError(f"{flag}: directory {str(path.parent)!r} does not exist")


def add_model_arguments(p, *, braking: bool = True, default: str | None = None) -> None:
    """The MODEL argument (shipped name or model file; optional when `default` names one)
    and the options that override it."""
    optional = {} if default is None else {"nargs": "?", "default": default}
    p.add_argument(
        "scenario",
        metavar="MODEL",
        **optional,
        help=f"a shipped model ({', '.join(shipped_models())}) or the path of a model file (.toml)"
        + ("" if default is None else f"; default {default}"),
    )
    if braking:
        p.add_argument(
            "--braking",
            type=finite("--braking"),
            metavar="S",
            help="braking length Δt_b, s (default: the model's [braking] time)",
        )
    p.add_argument(
        "--damping",
        type=finite("--damping"),
        metavar="C",
        help="damping of every beam SDE, N·m·s/rad (default: the model's)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        dest="overrides",
        help="override a model-file key, e.g. --set beams[0].stiffness_scale=1.1 (VALUE in TOML syntax; repeatable)",
    )


def model_overrides(args) -> dict:
    """{key path: value} from --braking, --damping and every --set KEY=VALUE."""
    overrides = {}
    for item in getattr(args, "overrides", []):
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise InputError(f"--set: expected KEY=VALUE, got {item!r}")
        try:
            value = tomllib.loads(f"value = {text}")["value"]
        except tomllib.TOMLDecodeError:
            value = text.strip()  # a bare word: a string
        except RecursionError:  # tomllib recurses once per nested array or inline table
            raise InputError(f"--set {key.strip()}: value nested too deeply; expected a TOML value") from None
        overrides[key.strip()] = value
    if getattr(args, "braking", None) is not None:
        overrides["braking.time"] = args.braking
    if getattr(args, "damping", None) is not None:
        overrides["beams[*].damping"] = {"per_sde": args.damping}
    return overrides


def scenario_of(args) -> Scenario:
    """The scenario of the MODEL argument with its overrides (ModelError on bad input)."""
    return load_scenario(args.scenario, model_overrides(args))


def require_braking(scenario: Scenario, command: str) -> None:
    """InputError unless the scenario brakes with the paper's profile (sweeps and optimisations need it)."""
    if scenario.braking_time is None:
        raise InputError(
            f'{command} needs a model with a [braking] table and drives of type "braking"; {scenario.source} has none'
        )


def output_directory(path: Path, flag: str = "--out") -> Path:
    """`path` (given by option `flag`) as an existing, writable directory (created if missing); InputError otherwise."""
    if path.exists() and not path.is_dir():
        raise InputError(f"{flag}: {str(path)!r} exists and is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f"{flag}: cannot create directory {str(path)!r}: {err.strerror or err}") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise InputError(f"{flag}: directory {str(path)!r} is not writable")
    return path


def plot_formats() -> set:
    """File formats the Agg canvas writes; InputError if matplotlib is missing."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise InputError("--plot needs matplotlib: pip install 'rfemb[plot]'") from None
    return set(FigureCanvasAgg(Figure()).get_supported_filetypes())
