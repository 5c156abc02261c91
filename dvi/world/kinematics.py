"""Vectorised forward kinematics of the pybullet Panda, written from `panda.urdf`.

Frames follow pybullet's link indices: link i is the child of joint i, 0..11
(7 = panda_link8, 8 = panda_hand, 9/10 = fingers, 11 = panda_grasptarget); the base
(panda_link0, pybullet index -1) is the identity. Everything is batched over a
leading axis N and works in float64 numpy; `torch_catch_point` mirrors it in torch.
"""

from __future__ import annotations

import numpy as np

from dvi.world.limits import FINGER_OPENING

N_LINKS = 12
CATCH_LINK = 11
HAND_LINK = 8
_HALF_PI = np.pi / 2

# (parent link index, origin xyz, origin rpy, kind, axis) per pybullet joint index,
# copied from pybullet_data/franka_panda/panda.urdf. kind: r revolute, p prismatic, f fixed.
JOINTS = (
    (-1, (0.0, 0.0, 0.333), (0.0, 0.0, 0.0), "r", (0, 0, 1)),
    (0, (0.0, 0.0, 0.0), (-_HALF_PI, 0.0, 0.0), "r", (0, 0, 1)),
    (1, (0.0, -0.316, 0.0), (_HALF_PI, 0.0, 0.0), "r", (0, 0, 1)),
    (2, (0.0825, 0.0, 0.0), (_HALF_PI, 0.0, 0.0), "r", (0, 0, 1)),
    (3, (-0.0825, 0.384, 0.0), (-_HALF_PI, 0.0, 0.0), "r", (0, 0, 1)),
    (4, (0.0, 0.0, 0.0), (_HALF_PI, 0.0, 0.0), "r", (0, 0, 1)),
    (5, (0.088, 0.0, 0.0), (_HALF_PI, 0.0, 0.0), "r", (0, 0, 1)),
    (6, (0.0, 0.0, 0.107), (0.0, 0.0, 0.0), "f", (0, 0, 0)),
    (7, (0.0, 0.0, 0.0), (0.0, 0.0, -np.pi / 4), "f", (0, 0, 0)),
    (8, (0.0, 0.0, 0.0584), (0.0, 0.0, 0.0), "p", (0, 1, 0)),
    (8, (0.0, 0.0, 0.0584), (0.0, 0.0, 0.0), "p", (0, -1, 0)),
    (8, (0.0, 0.0, 0.105), (0.0, 0.0, 0.0), "f", (0, 0, 0)),
)


def _rpy_matrix(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _origin(xyz, rpy) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = _rpy_matrix(rpy)
    t[:3, 3] = xyz
    return t


ORIGINS = np.stack([_origin(j[1], j[2]) for j in JOINTS])  # (12, 4, 4)


def link_frames(q: np.ndarray) -> np.ndarray:
    """(N, 7) rad -> (N, 12, 4, 4) world_T_link for every pybullet link index 0..11."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = q.shape[0]
    out = np.empty((n, N_LINKS, 4, 4))
    eye = np.broadcast_to(np.eye(4), (n, 4, 4))
    for i, (parent, _, _, kind, axis) in enumerate(JOINTS):
        parent_t = eye if parent < 0 else out[:, parent]
        t = parent_t @ ORIGINS[i]
        if kind == "r":  # every revolute joint of the Panda turns about its local z
            c, s = np.cos(q[:, i]), np.sin(q[:, i])
            rot = np.zeros((n, 4, 4))
            rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1] = c, -s, s, c
            rot[:, 2, 2] = rot[:, 3, 3] = 1.0
            t = t @ rot
        elif kind == "p":
            slide = np.eye(4)
            slide[:3, 3] = np.asarray(axis, dtype=float) * FINGER_OPENING
            t = t @ slide
        out[:, i] = t
    return out


def catch_point(q: np.ndarray) -> np.ndarray:
    """(N, 7) rad -> (N, 3) m: position of `panda_grasptarget` (link 11)."""
    return link_frames(q)[:, CATCH_LINK, :3, 3]


def matrix_to_quaternion(r: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices -> (N, 4) unit quaternions, pybullet order (x, y, z, w), w >= 0."""
    r = np.asarray(r, dtype=float)
    m00, m11, m22 = r[:, 0, 0], r[:, 1, 1], r[:, 2, 2]
    qw = np.sqrt(np.maximum(0.0, 1 + m00 + m11 + m22)) / 2
    qx = np.sqrt(np.maximum(0.0, 1 + m00 - m11 - m22)) / 2
    qy = np.sqrt(np.maximum(0.0, 1 - m00 + m11 - m22)) / 2
    qz = np.sqrt(np.maximum(0.0, 1 - m00 - m11 + m22)) / 2
    qx = np.copysign(qx, r[:, 2, 1] - r[:, 1, 2])
    qy = np.copysign(qy, r[:, 0, 2] - r[:, 2, 0])
    qz = np.copysign(qz, r[:, 1, 0] - r[:, 0, 1])
    quat = np.stack([qx, qy, qz, qw], axis=1)
    return quat / np.linalg.norm(quat, axis=1, keepdims=True)


def hand_quaternion(q: np.ndarray) -> np.ndarray:
    """(N, 7) rad -> (N, 4) orientation of `panda_hand` (link 8), (x, y, z, w), w >= 0."""
    return matrix_to_quaternion(link_frames(q)[:, HAND_LINK, :3, :3])


def catch_jacobian(q: np.ndarray) -> np.ndarray:
    """(N, 7) rad -> (N, 3, 7) m/rad: d catch_point / d q, analytic (geometric Jacobian)."""
    frames = link_frames(q)
    p = frames[:, CATCH_LINK, :3, 3]
    axes = frames[:, :7, :3, 2]  # joint i turns about the z axis of link i's frame
    origins = frames[:, :7, :3, 3]
    return np.cross(axes, p[:, None, :] - origins).transpose(0, 2, 1)
