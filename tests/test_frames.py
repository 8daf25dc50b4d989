"""The compiled frame kinematics against the NumPy reference (Eqs. 1a-1b) on random trees."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import rfemb
from conftest import random_tree  # tests/ is on sys.path under pytest
from rfemb.dynamics import frame_position, orientations
from rfemb.dynamics._frames import body_rotations, frame_positions


def _with_frames(rng, n=9):
    """A random tree with a frame on every body (at a random point), and random samples of q (5, 4, n)."""
    model = random_tree(rng, n)
    model = dataclasses.replace(model, frames={f"f{i}": (i, rng.normal(size=3)) for i in range(model.n)})
    return model, rng.normal(size=(5, 4, model.n))


@pytest.mark.parametrize("seed", range(4))
def test_frame_positions_equal_the_reference(seed):
    model, q = _with_frames(np.random.default_rng(seed))
    names = list(model.frames)[::-1]
    got = frame_positions(model, q, names)
    assert got.shape == (5, 4, len(names), 3)
    for k, name in enumerate(names):
        # the same sums and products in another order: round-off of metre-sized chains (measured ~1e-15)
        np.testing.assert_allclose(got[..., k, :], frame_position(model, q, name), rtol=0, atol=1e-13)


@pytest.mark.parametrize("seed", range(4))
def test_body_rotations_equal_the_reference(seed):
    model, q = _with_frames(np.random.default_rng(seed))
    bodies = np.arange(model.n)[::2]
    np.testing.assert_allclose(
        body_rotations(model, q, bodies), orientations(model, q)[0][..., bodies, :, :], rtol=0, atol=1e-13
    )


def test_one_sample_and_unknown_frames(rng):
    model, q = _with_frames(rng)
    np.testing.assert_allclose(frame_positions(model, q[0, 0], ["f3"])[0], frame_position(model, q[0, 0], "f3"))
    with pytest.raises(rfemb.ModelError, match="unknown frame 'nope'"):
        frame_positions(model, q, ["nope"])
    with pytest.raises(rfemb.ModelError, match="joint coordinates"):
        frame_positions(model, q[..., :-1], ["f1"])
