"""Reading TOML documents with exact error messages: file, key path, found, expected.

A :class:`Section` wraps one table of a parsed document and hands out its values checked
(type, finiteness, range, shape, unit), so that every problem becomes one
:class:`rfemb._errors.ModelFileError` that names the file and the key path
(``beams[0].sections``), says what was found and what was expected, and suggests the
closest known key for a misspelled one. Unread keys are errors too (:meth:`Section.done`).

Scalars may carry a unit as a string, ``"20 mm"`` or ``"45 deg"``; the unit must belong
to the key's dimension (:data:`UNITS`) and the value is returned in SI units.
"""

from __future__ import annotations

import copy
import difflib
import errno
import math
import re
import tomllib
from pathlib import Path

import numpy as np

from rfemb._errors import ModelFileError
from rfemb._validate import bounds, within

__all__ = [
    "Section",
    "UNITS",
    "REQUIRED",
    "MAX_FILE_BYTES",
    "MAX_DEPTH",
    "MAX_TABLES",
    "read_toml",
    "parse_key_path",
    "apply_overrides",
    "did_you_mean",
]

MAX_FILE_BYTES = 2**20
"""Largest TOML file read (1 MiB; a 1000-section beam from element data takes ~100 kB)."""

MAX_DEPTH = 16
"""Most levels of tables and arrays nested below the document (``beams[0].elements.perpendicular``
with its rows is 5); the same bound holds for a key path and for an override's value."""

MAX_TABLES = 1000
"""Most tables in one array of tables (``[[joints]]``, ``[[beams]]``, ``[[drives]]``, ...)."""

MAX_KEY_PATH = 200
"""Longest key path accepted by an override (characters), e.g. ``beams[0].damping.per_sde``."""

REQUIRED = object()
"""Marker default: the key must be present."""

UNITS = {
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3},
    "angle": {"rad": 1.0, "deg": math.pi / 180.0},
    "time": {"s": 1.0, "ms": 1e-3},
    "mass": {"kg": 1.0, "g": 1e-3},
    "angular speed": {"rad/s": 1.0, "deg/s": math.pi / 180.0},
    "linear speed": {"m/s": 1.0, "mm/s": 1e-3},
    "pressure": {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "GPa": 1e9},
    "density": {"kg/m3": 1.0, "kg/m^3": 1.0, "g/cm3": 1e3, "g/cm^3": 1e3},
}
"""Accepted units of each dimension and their factor to SI; the first one is SI."""

_QUANTITY = re.compile(r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S+)\s*")


def did_you_mean(name: str, names) -> str:
    """`` (did you mean 'x'?)`` for the closest of `names`, or ""."""
    close = difflib.get_close_matches(str(name), [str(n) for n in names], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _article(noun: str) -> str:
    return ("an " if noun[0] in "aeiou" else "a ") + noun


def _kind(value) -> str:
    """The TOML name of a value's type, for messages."""
    return {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "an array",
        dict: "a table",
    }.get(type(value), type(value).__name__)


def _show(value) -> str:
    """A short rendering of `value` for messages."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def read_toml(path: Path, name: str | None = None) -> tuple[dict, bytes]:
    """(document, raw bytes) of a TOML file; ModelFileError for an unreadable file, one larger
    than :data:`MAX_FILE_BYTES`, invalid TOML or nesting deeper than :data:`MAX_DEPTH`."""
    label = name or str(path)
    try:
        raw = read_limited(path, MAX_FILE_BYTES)
    except OSError as err:
        raise ModelFileError(label, "", f"cannot read the file ({err.strerror or err})") from None
    if raw is None:
        raise ModelFileError(label, "", f"larger than {MAX_FILE_BYTES} bytes; expected a TOML file of at most 1 MiB")
    return parse_toml(raw, label), raw


def read_limited(path: Path, limit: int) -> bytes | None:
    """The bytes of the regular file `path`, or None when it holds more than `limit` bytes (it
    never reads more than `limit` + 1); OSError as open() raises it, and for a device, a pipe
    or a folder (which could be endless or block)."""
    if Path(path).exists() and not Path(path).is_file():
        raise OSError(errno.EINVAL, "not a regular file")
    with open(path, "rb") as fh:
        raw = fh.read(limit + 1)
    return raw if len(raw) <= limit else None


def parse_toml(raw: bytes, label: str) -> dict:
    """The document of TOML text `raw` (UTF-8, a byte-order mark allowed); ModelFileError
    naming `label` for text that is not UTF-8, not TOML or nested deeper than :data:`MAX_DEPTH`."""
    try:
        document = tomllib.loads(raw.decode("utf-8-sig"))
    except UnicodeDecodeError:
        raise ModelFileError(label, "", "not UTF-8 text; expected a TOML file") from None
    except tomllib.TOMLDecodeError as err:
        raise ModelFileError(label, "", f"invalid TOML ({err})") from None
    except RecursionError:  # tomllib recurses once per nested array or inline table
        raise ModelFileError(label, "", _too_deep("tables and arrays nested")) from None
    check_depth(document, label, "")
    return document


def _too_deep(what: str) -> str:
    return f"{what} more than {MAX_DEPTH} levels deep; expected at most {MAX_DEPTH}"


def nesting_depth(value) -> int:
    """Levels of tables (dict) and arrays (list) in `value`: 0 for a scalar, [1] is 1, {a = [1]} 2.

    Iterative, so any depth is measured without recursion; only tables and arrays are visited.
    """
    nested = (dict, list)
    if not isinstance(value, nested):
        return 0
    deepest, stack = 1, [(value, 1)]
    while stack:
        node, depth = stack.pop()
        deepest = max(deepest, depth)
        children = node.values() if isinstance(node, dict) else node
        stack.extend((child, depth + 1) for child in children if isinstance(child, nested))
    return deepest


def check_depth(value, file: str, key: str = "", above: int = -1) -> None:
    """ModelFileError unless `value` nests at most :data:`MAX_DEPTH` levels of tables and
    arrays below the document.

    Args:
      value: a document (the default `above` = -1 leaves the document itself out) or an
        override's value.  file: file label.  key: its key path, for the message.
      above: the levels of tables and arrays that hold `value` (a key path of n tokens: n - 1).
    """
    if above + nesting_depth(value) > MAX_DEPTH:
        raise ModelFileError(file, key, _too_deep("tables and arrays nested"))


class Section:
    """One table of a document, at key path `path` of file `file`.

    Args:
      table: the parsed table.  file: file label for messages.  path: key path of the table
        ("" for the document).  allowed: every key the table may hold.
    """

    def __init__(self, table, file: str, path: str, allowed):
        self.file, self.path, self.allowed = file, path, tuple(allowed)
        if not isinstance(table, dict):
            raise ModelFileError(file, path, f"found {_kind(table)} {_show(table)}; expected a table")
        self.table = table
        for key in table:
            if key not in self.allowed:
                raise self.error(
                    key, f"unknown key{did_you_mean(key, self.allowed)}; expected one of: {', '.join(self.allowed)}"
                )

    def key(self, key: str) -> str:
        """Key path of `key` in this table."""
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str | None, problem: str) -> ModelFileError:
        """The error for `key` of this table (None: the table itself)."""
        return ModelFileError(self.file, self.path if key is None else self.key(key), problem)

    def __contains__(self, key: str) -> bool:
        return key in self.table

    def raw(self, key: str, default=REQUIRED):
        """The value of `key` unchecked; a missing required key is an error."""
        if key in self.table:
            return self.table[key]
        if default is REQUIRED:
            raise self.error(key, "missing; this key is required")
        return default

    def number(
        self,
        key: str,
        default=REQUIRED,
        *,
        unit: str | None = None,
        low: float | None = None,
        strict: bool = False,
        high: float | None = None,
        integer: bool = False,
    ):
        """A finite number (SI units; a string "VALUE UNIT" when `unit` names a dimension),
        ≥ `low` (> with `strict`), ≤ `high`; an int when `integer`."""
        if key not in self.table and default is not REQUIRED:
            return default
        value = self.raw(key)
        where = self.key(key)
        if integer:
            if not isinstance(value, int) or isinstance(value, bool):
                raise ModelFileError(self.file, where, f"found {_kind(value)} {_show(value)}; expected an integer")
            if abs(value) > 2**53:
                raise ModelFileError(self.file, where, f"found {_show(value)}; expected an integer of magnitude ≤ 2^53")
        else:
            value = self._quantity(where, value, unit)
        if not math.isfinite(value):
            raise ModelFileError(self.file, where, f"found {value}; expected a finite number")
        if not within(value, low, strict, high):
            text, _ = bounds(low, strict, high)
            raise ModelFileError(self.file, where, f"found {value:g}; expected a number {text}")
        return value

    def _quantity(self, where: str, value, unit: str | None) -> float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            try:
                return float(value)
            except OverflowError:  # an integer beyond the float range
                raise ModelFileError(
                    self.file, where, f"found {_show(value)}, too large; expected a finite number"
                ) from None
        if isinstance(value, str) and unit is not None:
            units = UNITS[unit]
            match = _QUANTITY.fullmatch(value)
            if match and match.group(2) in units:
                return float(match.group(1)) * units[match.group(2)]
            found = f"unit {match.group(2)!r}" if match else f"{value!r}"
            raise ModelFileError(
                self.file,
                where,
                f"found {found}; expected {_article(unit)} as a number in "
                f'{next(iter(units))} or a string like "1.5 {list(units)[-1]}" '
                f"(units: {', '.join(units)})",
            )
        expected = f"a number ({_article(unit)} in {next(iter(UNITS[unit]))})" if unit else "a number"
        raise ModelFileError(self.file, where, f"found {_kind(value)} {_show(value)}; expected {expected}")

    def string(self, key: str, default=REQUIRED, *, choices=None) -> str:
        """A string, one of `choices` when given."""
        if key not in self.table and default is not REQUIRED:
            return default
        value = self.raw(key)
        if not isinstance(value, str):
            raise self.error(key, f"found {_kind(value)} {_show(value)}; expected a string")
        if choices is not None and value not in choices:
            raise self.error(
                key, f"found {value!r}{did_you_mean(value, choices)}; expected one of: {', '.join(map(repr, choices))}"
            )
        return value

    def array(self, key: str, default=REQUIRED, *, shape=None, unit: str | None = None) -> np.ndarray:
        """A finite float array; `shape` a tuple with None for any length (scalars allowed
        when `shape` is ()); strings with units are accepted element-wise."""
        if key not in self.table and default is not REQUIRED:
            return default
        value = self.raw(key)
        where = self.key(key)
        flat = self._flatten(where, value, unit)
        try:
            arr = np.array(flat, dtype=float)
        except ValueError:  # ragged nesting
            raise ModelFileError(
                self.file, where, f"found a ragged array {_show(value)}; expected {_shape_text(shape)}"
            ) from None
        if shape is not None and (
            arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape))
        ):
            raise ModelFileError(
                self.file, where, f"found shape {arr.shape} {_show(value)}; expected {_shape_text(shape)}"
            )
        if not np.isfinite(arr).all():
            raise ModelFileError(self.file, where, f"found non-finite values {_show(value)}; expected finite numbers")
        return arr

    def _flatten(self, where: str, value, unit):
        """Nested lists of numbers, quantities converted; anything else is an error."""
        if isinstance(value, list):
            return [self._flatten(where, v, unit) for v in value]
        return self._quantity(where, value, unit)

    def vector(self, key: str, default=REQUIRED, *, unit: str | None = None, axis: bool = False) -> np.ndarray:
        """A (3,) vector; with `axis`, also "x", "y", "z", "-x", ... and a non-zero length."""
        value = self.raw(key, default)
        if axis and isinstance(value, str):
            named = {"x": 0, "y": 1, "z": 2}
            sign, name = (-1.0, value[1:]) if value.startswith("-") else (1.0, value)
            if name not in named:
                raise self.error(key, f'found {value!r}; expected "x", "y", "z" (optionally with \'-\') or [x, y, z]')
            v = np.zeros(3)
            v[named[name]] = sign
            return v
        if key not in self.table:
            return np.asarray(default, dtype=float)
        v = self.array(key, shape=(3,), unit=unit)
        if axis and not np.linalg.norm(v) > 1e-12:
            raise self.error(key, f"found {v.tolist()}, a zero-length axis; expected a non-zero direction")
        return v

    def section(self, key: str, allowed, *, optional: bool = True) -> Section:
        """The sub-table `key` (an empty one when absent and `optional`)."""
        value = self.raw(key, {} if optional else REQUIRED)
        return Section(value, self.file, self.key(key), allowed)

    def sections(self, key: str, allowed, *, optional: bool = True) -> list[Section]:
        """The array of tables `key` (``[[key]]``), each a :class:`Section`."""
        value = self.raw(key, [] if optional else REQUIRED)
        if not isinstance(value, list):
            raise self.error(key, f"found {_kind(value)} {_show(value)}; expected an array of tables ([[{key}]])")
        if len(value) > MAX_TABLES:
            raise self.error(key, f"found {len(value)} tables; expected at most {MAX_TABLES}")
        return [Section(v, self.file, f"{self.key(key)}[{i}]", allowed) for i, v in enumerate(value)]


def _shape_text(shape) -> str:
    if shape is None:
        return "an array of numbers"
    if shape == ():
        return "a number"
    dims = " × ".join("any" if s is None else str(s) for s in shape)
    return f"an array of shape {dims}"


_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[(?:\d+|\*)\])*)")

EVERY = "*"
"""Key-path index ``[*]``: every entry of the array."""


def parse_key_path(path: str) -> list:
    """``"beams[0].damping.per_sde"`` -> ["beams", 0, "damping", "per_sde"] (``[*]`` gives
    :data:`EVERY`); ValueError if malformed."""
    if len(path) > MAX_KEY_PATH:
        raise ValueError(f"key path of {len(path)} characters; expected at most {MAX_KEY_PATH}")
    tokens = []
    for part in path.split("."):
        match = _TOKEN.fullmatch(part)
        if not match:
            raise ValueError(
                f"malformed key path {path!r}: expected keys separated by '.', "
                "each optionally followed by [index] or [*], e.g. beams[0].sections"
            )
        tokens.append(match.group(1))
        tokens.extend(EVERY if i == EVERY else int(i) for i in re.findall(r"\[(\d+|\*)\]", match.group(2)))
    return tokens


def apply_overrides(document: dict, overrides, file: str) -> dict:
    """`document` with every ``key path -> value`` of `overrides` set, in place: a document as
    :func:`read_toml` returns it (its nesting checked), which nothing else holds.

    Missing tables on the way are created; list indices must exist, ``[*]`` sets the key in
    every entry (each a copy of the value). The values are checked later, with the rest of the
    document.
    """
    for path, value in dict(overrides or {}).items():
        try:
            tokens = parse_key_path(path)
        except ValueError as err:
            raise ModelFileError(file, path, str(err)) from None
        check_depth(value, file, path, len(tokens) - 1)
        _set(document, tokens, value, [], file)
    return document


def _set(node, tokens, value, done, file) -> None:
    """Set `value` at `tokens` below `node` (`done`: the tokens walked so far)."""
    token, rest = tokens[0], tokens[1:]
    where = _join(done + [token])
    if isinstance(token, int) or token == EVERY:
        if not isinstance(node, list):
            raise ModelFileError(file, where, f"override: found {_kind(node)}; expected an array here")
        if token != EVERY and token >= len(node):
            raise ModelFileError(file, where, f"override: index out of range; the file has {len(node)} entries")
        if token == EVERY and not node:
            raise ModelFileError(file, where, "override: the file has no entries here; expected at least one")
        indices = range(len(node)) if token == EVERY else [token]
        for i in indices:
            if rest:
                _set(node[i], rest, value, done + [i], file)
            else:
                node[i] = copy.deepcopy(value)
        return
    if not isinstance(node, dict):
        raise ModelFileError(file, where, f"override: found {_kind(node)} before {token!r}; expected a table")
    if rest:
        _set(node.setdefault(token, [] if rest[0] == EVERY else {}), rest, value, done + [token], file)
    else:
        node[token] = copy.deepcopy(value)


def _join(tokens) -> str:
    text = ""
    for t in tokens:
        text += f"[{t}]" if isinstance(t, int) or t == EVERY else (f".{t}" if text else t)
    return text
