"""The state vector: public order, units, and MuJoCo's own order.

Public order everywhere (arrays, files, logs): body heave, roll, pitch, then the wheel heaves,
each measured from the static equilibrium. MuJoCo's dof order is heave, pitch, roll, wheels (the
joint order that makes its mass matrix the paper's constant diagonal, docs/model.md): only the
model and engine layers see it, through qpos_from_public / public_from_qpos.
"""

from __future__ import annotations

import numpy as np

from .errors import ParameterError

COORDINATES = ("z_s", "phi", "theta", "z_fl", "z_fr", "z_rl", "z_rr")
CORNERS = ("fl", "fr", "rl", "rr")
UNITS = {"z_s": "m", "phi": "rad", "theta": "rad", "z_fl": "m", "z_fr": "m", "z_rl": "m", "z_rr": "m"}
#: the 14 state components, q then qdot
STATE_NAMES = COORDINATES + tuple(f"d{c}" for c in COORDINATES)

#: public q = qpos[QPOS_OF_PUBLIC]
QPOS_OF_PUBLIC = np.array([0, 2, 1, 3, 4, 5, 6])
#: qpos = q[PUBLIC_OF_QPOS]
PUBLIC_OF_QPOS = np.argsort(QPOS_OF_PUBLIC)
#: the same for a full state: (q, qdot) = (qpos, qvel)[QPOS_OF_PUBLIC_14]
QPOS_OF_PUBLIC_14 = np.concatenate([QPOS_OF_PUBLIC, 7 + QPOS_OF_PUBLIC])


def qpos_from_public(q) -> np.ndarray:
    return np.asarray(q, float)[..., PUBLIC_OF_QPOS]


def public_from_qpos(qpos) -> np.ndarray:
    return np.asarray(qpos, float)[..., QPOS_OF_PUBLIC]


def initial_state(q0=None, qdot0=None, n: int | None = None) -> np.ndarray:
    """The public start state (14,) -- or (n, 14) for n runs, broadcast from one state or given per
    run -- from q0, qdot0 (default: rest); refuses anything but finite values of that shape."""
    parts = []
    for name, x in (("q0", q0), ("qdot0", qdot0)):
        x = np.zeros(7) if x is None else np.asarray(x, float)
        ok = x.shape == (7,) if n is None else x.shape in ((7,), (n, 7))
        if not ok or not np.all(np.isfinite(x)):
            raise ParameterError(name, f"an array of shape {x.shape}" if x.shape != (7,) else "non-finite values",
                                 "7 finite values in the order " + ", ".join(COORDINATES)
                                 + ("" if n is None else f" (or an array ({n}, 7), one per run)"))
        parts.append(x if n is None else np.broadcast_to(x, (n, 7)))
    return np.concatenate(parts, axis=-1)
