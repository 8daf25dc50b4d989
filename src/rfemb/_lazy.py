"""A package's public names imported on first use (PEP 562), so that a command loads only the modules it needs.

Each package ``__init__`` lists its public names as ``from module import Name as Name`` under
``if TYPE_CHECKING:`` (what type checkers and readers see) and ends with
``__getattr__, __dir__ = lazy_exports(__name__, __file__)``: the first ``package.Name`` imports
``module`` then, not when the package is imported. ``rfemb check planar`` thereby loads neither Numba,
SciPy's linear algebra nor the integrators (tests/test_startup.py), and ``rfemb simulate`` not the planner,
the MJCF writer or URDF.
"""

from __future__ import annotations

import ast
import importlib
from collections.abc import Callable

__all__ = ["lazy_exports"]


def _exports(init_file: str) -> dict[str, tuple[str, str]]:
    """Public name -> (module, name in it) of the ``from module import name as Name`` lines of the ``if
    TYPE_CHECKING:`` block of the package ``__init__`` at `init_file`."""
    with open(init_file, encoding="utf-8") as source:
        tree = ast.parse(source.read(), init_file)
    block = next(node for node in tree.body if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING")
    return {
        alias.asname or alias.name: (line.module, alias.name)
        for line in block.body
        if isinstance(line, ast.ImportFrom)
        for alias in line.names
    }


def lazy_exports(package: str, init_file: str) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """The module ``__getattr__`` and ``__dir__`` of `package`, importing each public name on first use.

    Args:
      package: the package's ``__name__``.
      init_file: its ``__init__.py`` (``__file__``), whose ``if TYPE_CHECKING:`` block lists the names.
    """
    exports = _exports(init_file)
    namespace = importlib.import_module(package).__dict__

    def __getattr__(name: str) -> object:
        try:
            module, attribute = exports[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        if module == package:  # a subpackage (`from rfemb import analysis as analysis`)
            value = importlib.import_module(f"{package}.{attribute}")
        else:
            value = getattr(importlib.import_module(module), attribute)
        namespace[name] = value  # later lookups skip this function
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(exports))

    return __getattr__, __dir__
