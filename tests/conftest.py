"""Shared fixtures: random trees and the paper's scenarios."""

from __future__ import annotations

import numpy as np
import pytest

import rfemb
from rfemb.paper import planar, spatial


def random_inertia(rng: np.random.Generator, scale: float = 0.1) -> np.ndarray:
    """A physically valid inertia tensor (3, 3): the second moments of a random mass
    distribution (so the triangle inequality holds), in a random orientation."""
    s = rng.uniform(0.05, 1.0, 3) * scale
    principal = np.diag([s[1] + s[2], s[0] + s[2], s[0] + s[1]])
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q @ principal @ Q.T


def random_tree(
    rng: np.random.Generator, n: int = 8, *, prismatic: float = 0.3, massless: float = 0.15, gravity=None
) -> rfemb.model.Model:
    """A random branching tree: random parents (predecessors first, not depth-first),
    revolute and prismatic joints about random axes, random placements, masses, COMs and
    inertias, with some massless connector bodies (never leaves)."""
    b = rfemb.model.TreeBuilder(gravity=rng.normal(size=3) * 5 if gravity is None else gravity)
    parents = [int(rng.integers(-1, i)) if i else -1 for i in range(n)]
    for i, parent in enumerate(parents):
        kind = b.prismatic if rng.random() < prismatic else b.revolute
        kind(
            f"j{i}",
            parent=None if parent < 0 else parent,
            axis=rng.normal(size=3),
            origin=rng.normal(size=3) * 0.5,
            stiffness=rng.uniform(0, 10),
            damping=rng.uniform(0, 1),
        )
        leaf = i not in parents
        if leaf or rng.random() >= massless:  # a massless body never ends a branch
            b.add_mass(i, mass=rng.uniform(0.1, 2.0), com=rng.normal(size=3) * 0.3, inertia=random_inertia(rng))
    return b.compile()


def assert_one_line_error(argv, fragment: str, capsys) -> None:
    """`rfemb argv` exits 2 with nothing on stdout and one `rfemb: error:` line naming `fragment`."""
    from rfemb.cli import main

    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rfemb: error:") and fragment in lines[0], captured.err


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


@pytest.fixture(scope="session")
def planar_scenario():
    return planar()


@pytest.fixture(scope="session")
def spatial_scenario():
    return spatial()


def pytest_collection_modifyitems(items):
    """A test that starts Dask clusters is slow too (`pytest -m "not slow"` leaves it out)."""
    for item in items:
        if item.get_closest_marker("cluster"):
            item.add_marker(pytest.mark.slow)
