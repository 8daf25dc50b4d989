"""The public API is deliberate: docs/api.md lists exactly what each package exports
(`__all__`), every listed name imports, no name has two public homes, and every module
below the packages is private (`_name.py`): the packages are the only public paths."""

from __future__ import annotations

import importlib
import pkgutil
import re
from pathlib import Path

import pytest

import rfemb

PAGE = Path(__file__).resolve().parents[1] / "docs" / "api.md"
PACKAGES = (
    "rfemb",
    "rfemb.model",
    "rfemb.dynamics",
    "rfemb.integrate",
    "rfemb.analysis",
    "rfemb.io",
    "rfemb.studies",
    "rfemb.paper",
    "rfemb.view",
    "rfemb.validation",
)
LAYERS = PACKAGES[1:]


def documented() -> dict[str, list[str]]:
    """Package -> names, in the order of docs/api.md (`## `pkg`` headings, `- `name`:` items)."""
    names: dict[str, list[str]] = {}
    package = None
    for line in PAGE.read_text(encoding="utf-8").splitlines():
        if heading := re.fullmatch(r"## `(rfemb[\w.]*)`", line):
            package = heading.group(1)
            names[package] = []
        elif item := re.match(r"- `(\w+)`:", line):
            assert package is not None, f"docs/api.md: {line!r} is listed before any package heading"
            names[package].append(item.group(1))
    return names


def test_the_page_lists_every_package():
    assert list(documented()) == list(PACKAGES)


@pytest.mark.parametrize("package", PACKAGES)
def test_the_page_equals_the_exports(package):
    module = importlib.import_module(package)
    assert sorted(documented()[package]) == sorted(module.__all__)
    assert len(set(module.__all__)) == len(module.__all__), f"{package}.__all__ lists a name twice"
    for name in module.__all__:
        assert hasattr(module, name), f"{package}.{name} is listed but not importable"


def test_no_name_has_two_public_homes():
    homes: dict[str, list[str]] = {}
    for package in PACKAGES:
        for name in importlib.import_module(package).__all__:
            if not (package == "rfemb" and name in {p.rsplit(".", 1)[1] for p in LAYERS}):
                homes.setdefault(name, []).append(package)
    assert {name: where for name, where in homes.items() if len(where) > 1} == {}


def test_modules_are_private():
    public = []
    for info in pkgutil.walk_packages(rfemb.__path__, "rfemb."):
        last = info.name.rsplit(".", 1)[1]
        if not info.ispkg and not last.startswith("_"):
            public.append(info.name)
    assert public == []
