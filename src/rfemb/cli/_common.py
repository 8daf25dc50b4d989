"""Shared pieces of the command line: one-line errors, number parsing, scenario defaults."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import tempfile
from pathlib import Path

from ..scenarios import SCENARIOS

__all__ = ["InputError", "Parser", "finite", "positive_int", "scenario_defaults", "check_output", "atomic_write",
           "DEFAULTS"]

DEFAULTS = {"planar": {"braking": 0.509, "damping": 1.0}, "spatial": {"braking": 2.0, "damping": 10.0}}
"""Default braking length (s) and SDE damping (N·m·s/rad) of each scenario."""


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


@contextlib.contextmanager
def atomic_write(path: Path, mode: str = "w"):
    """Open a temporary file next to `path`; it replaces `path` only if the block succeeds."""
    fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".", prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def scenario_defaults(args) -> tuple[float, float]:
    """(braking, damping) from `args.scenario`, `args.braking`, `args.damping`, defaults filled in."""
    if args.scenario not in SCENARIOS:
        raise InputError(f"unknown scenario {args.scenario!r}; expected one of: {', '.join(SCENARIOS)}")
    defaults = DEFAULTS[args.scenario]
    braking = defaults["braking"] if getattr(args, "braking", None) is None else args.braking
    damping = defaults["damping"] if args.damping is None else args.damping
    return braking, damping
