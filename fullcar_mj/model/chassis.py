"""The chassis' orientation from its roll and pitch, as MuJoCo composes its two hinges: rotation
matrices and quaternions (what a drawing of the car or a point on the body needs)."""

from __future__ import annotations

import numpy as np


def body_quaternion_xyzw(phi, theta) -> np.ndarray:
    """Rotation of the chassis as rerun quaternions (x, y, z, w), shape (N, 4).

    MuJoCo composes the chassis joints pitch (hinge y) then roll (hinge x about the pitched frame),
    R = Ry(theta) Rx(phi), i.e. q = q_y(theta) * q_x(phi) = (w, x, y, z) =
    (cos t cos p, cos t sin p, sin t cos p, -sin t sin p) with t = theta/2, p = phi/2.
    """
    p, t = np.asarray(phi, float) / 2, np.asarray(theta, float) / 2
    cp, sp, ct, st = np.cos(p), np.sin(p), np.cos(t), np.sin(t)
    return np.stack([ct * sp, st * cp, -st * sp, ct * cp], axis=-1)


def rotation_matrices(phi, theta) -> np.ndarray:
    """R = Ry(theta) Rx(phi), shape (N, 3, 3)."""
    phi, theta = np.asarray(phi, float), np.asarray(theta, float)
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    z, o = np.zeros_like(phi), np.ones_like(phi)
    Ry = np.stack([np.stack([ct, z, st], -1), np.stack([z, o, z], -1), np.stack([-st, z, ct], -1)], -2)
    Rx = np.stack([np.stack([o, z, z], -1), np.stack([z, cp, -sp], -1), np.stack([z, sp, cp], -1)], -2)
    return Ry @ Rx
