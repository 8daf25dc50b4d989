"""Bridges to peer libraries (optional dependencies, imported on use)."""

from __future__ import annotations

import numpy as np

from rfemb.model import JointKind, Model

__all__ = ["depth_first_order", "to_pinocchio"]


def depth_first_order(model: Model) -> np.ndarray:
    """Joint indices (n,) in depth-first order (each subtree contiguous)."""
    children = [[] for _ in range(model.n + 1)]
    for i, p in enumerate(model.parent):
        children[p + 1].append(i)
    order, stack = [], list(reversed(children[0]))
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(reversed(children[i + 1]))
    return np.array(order, dtype=np.intp)


def to_pinocchio(model: Model):
    """The same tree as a ``pinocchio.Model`` (requires PyPI ``pin``).

    Pinocchio needs its joints in depth-first order, rfemb only needs predecessors first,
    so the joints are re-ordered: Pinocchio's coordinate k is rfemb's ``order[k]``
    (``q_pin = q[order]``). Placements are pure translations (body frames are parallel at
    q = 0). Joint spring-dampers are not transferred (Pinocchio's RNEA and CRBA have
    none), so ``pinocchio.rnea(pm, data, q[order], v[order], 0)`` equals rfemb's F(q, v)[order].

    Returns:
      (pinocchio.Model, order (n,) int).
    """
    import pinocchio as pin

    order = depth_first_order(model)
    pin_id = {-1: 0}
    pm = pin.Model()
    pm.gravity.linear = np.asarray(model.gravity, dtype=float)
    for i in order:
        axis = np.asarray(model.axis[i], dtype=float)
        if model.kind[i] == JointKind.REVOLUTE:
            joint = pin.JointModelRevoluteUnaligned(axis)
        else:
            joint = pin.JointModelPrismaticUnaligned(axis)
        placement = pin.SE3(np.eye(3), np.asarray(model.origin[i], dtype=float))
        jid = pm.addJoint(pin_id[int(model.parent[i])], joint, placement, model.names[i])
        pin_id[int(i)] = jid
        inertia = pin.Inertia(
            float(model.mass[i]), np.asarray(model.com[i], dtype=float), np.asarray(model.inertia[i], dtype=float)
        )
        pm.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
    return pm, order
