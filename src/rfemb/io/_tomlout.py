"""TOML text of a model-file document (the plain dicts, lists, strings and numbers that
:func:`rfemb.io._schema.read_toml` returns), so that a changed document is a model file again."""

from __future__ import annotations

import json
import math

from rfemb._errors import ModelError

__all__ = ["toml_text"]


def toml_text(document: dict, header: str = "") -> str:
    """The TOML text of `document`: its plain keys first, then its tables and arrays of tables (nested tables
    inside them inline); `header` (lines) goes first as comments."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    tables = {k: v for k, v in document.items() if isinstance(v, dict)}
    arrays = {k: v for k, v in document.items() if isinstance(v, list) and v and all(isinstance(x, dict) for x in v)}
    lines += [f"{_key(k)} = {_value(v)}" for k, v in document.items() if k not in tables and k not in arrays]
    for key, table in tables.items():
        lines += ["", f"[{_key(key)}]"] + [f"{_key(k)} = {_value(v)}" for k, v in table.items()]
    for key, entries in arrays.items():
        for entry in entries:
            lines += ["", f"[[{_key(key)}]]"] + [f"{_key(k)} = {_value(v)}" for k, v in entry.items()]
    return "\n".join(lines) + "\n"


def _key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() and key.isascii() else json.dumps(key)


def _value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ModelError(f"a model file cannot hold the non-finite number {value!r}")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items()) + " }"
    raise ModelError(f"a model file cannot hold {type(value).__name__} {value!r}")
