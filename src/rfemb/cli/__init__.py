"""The ``rfemb`` command line (DESIGN §4): one private module per subcommand.

Bad input prints one line on stderr and exits with status 2; a numerical failure prints
one line naming the time and exits with status 1.
"""

from __future__ import annotations

import importlib
import os
import sys
import warnings

from rfemb._errors import ModelError, SimulationError
from rfemb._version import __version__

from ._common import InputError, Parser

__all__ = ["main"]

SUBCOMMANDS = {
    "simulate": "_simulate",
    "modes": "_modes",
    "sweep": "_sweep",
    "optimize": "_optimize",
    "figures": "_figures",
    "export": "_export",
    "check": "_check",
    "study": "_study",
    "stiffness-study": "_robustness",
    "compare-stops": "_stops",
    "view": "_view",
    "replay": "_replay",
    "identify": "_identify",
    "plan": "_plan",
}
"""Subcommand -> its module, which has ``register(subparsers)`` and sets ``run(args) -> int`` as default.

A command line naming one of them imports that module alone (start-up: the others' imports, e.g. the paper's
figures or Dask, are not paid for); any other (``--help``, a typo) registers them all."""


def _parser(argv) -> Parser:
    """The parser of `argv`: the subcommand it names, or every subcommand."""
    p = Parser(prog="rfemb", description="Robots carrying elastic beams: simulate the paper's scenarios.")
    p.add_argument("--version", action="version", version=f"rfemb {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    named = next((a for a in argv if not a.startswith("-")), None)  # the top level takes no option values
    for name in [named] if named in SUBCOMMANDS else SUBCOMMANDS:
        importlib.import_module(f"{__name__}.{SUBCOMMANDS[name]}").register(sub)
    return p


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"rfemb: warning: {message}", file=sys.stderr)


def _checked_argv(argv) -> list[str]:
    """The arguments, InputError for one holding a NUL character (no file name can)."""
    argv = list(argv)
    bad = next((arg for arg in argv if "\0" in arg), None)
    if bad is not None:
        raise InputError(f"argument {bad!r} contains a NUL character; expected text without one")
    return argv


def main(argv=None) -> int:
    """Entry point of the ``rfemb`` console script; returns the exit status."""
    warnings.showwarning = _one_line_warning
    try:
        argv = _checked_argv(sys.argv[1:] if argv is None else argv)
        args = _parser(argv).parse_args(argv)
        return args.run(args)
    except (InputError, ModelError) as err:
        print(f"rfemb: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # stdout closed early (piped into `head`): stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as err:  # an output path that cannot be written
        print(f"rfemb: error: {err.strerror or err}: {err.filename or ''}".rstrip(": "), file=sys.stderr)
        return 2
    except SimulationError as err:
        print(f"rfemb: simulation failed: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
