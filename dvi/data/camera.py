"""The task camera, defined once: the RGB-D camera `dvi scenarios` writes into every scenarios file and the
one a `Scenarios` built without camera arguments has, plus `look_at`, the pose maths both use.

It lives in the data layer (below tracking, tasks and evaluation) so that `Scenarios`' defaults can use it;
the pinhole model itself is `dvi.tracking.camera.Camera`. Camera axes are OpenCV's (x right, y down,
z forward); a pose is world_T_camera (4x4).
"""

from __future__ import annotations

import numpy as np

from dvi.errors import InputError

#: A fixed (tripod or wall) RGB-D camera 3.2 m to the robot's right at 1.3 m, looking across the throwing
#: lane at (1.7, 0, 0.8): from there it sees the throws early and the whole catch region (on the dev throws,
#: seeds 5-7, 98.9% of the frames and 99.6% of the catch region; docs/tracking.md).
DEFAULT_EYE = (1.5, -3.2, 1.3)  # m
DEFAULT_LOOK_AT = (1.7, 0.0, 0.8)  # m
#: fx, fy, cx, cy (px): a RealSense D435 depth stream at 640x480 (~80 x 64 degree field of view).
DEFAULT_INTRINSICS = (385.0, 385.0, 320.0, 240.0)
DEFAULT_RESOLUTION = (640, 480)  # px
DEFAULT_RATE = 60.0  # Hz
DEFAULT_LATENCY = 0.02  # s from capture to the frame's availability
DEFAULT_PIXEL_NOISE = 1.0  # px std of u and v
DEFAULT_DEPTH_NOISE = (0.001, 0.0025)  # depth std = a + b Z^2 (m, 1/m)


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """world_T_camera (4, 4), OpenCV axes, of a camera at `eye` (m) whose optical axis points at `target` (m).

    x = axis x up (right in the image), y = axis x x (down in the image), z = the axis.
    """
    eye, target, up = (np.asarray(a, dtype=float) for a in (eye, target, up))
    z = target - eye
    if np.linalg.norm(z) < 1e-9:
        raise InputError("camera eye and look-at point must differ")
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise InputError("camera must not look straight up or down (its 'up' is the world z axis)")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, eye
    return pose


def default_camera_pose() -> np.ndarray:
    """world_T_camera (4, 4) of the task camera."""
    return look_at(DEFAULT_EYE, DEFAULT_LOOK_AT)
