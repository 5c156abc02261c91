"""The task camera's one definition: `look_at`'s axes and refusals, and the default pose it gives."""

import numpy as np
import pytest

from dvi.data.camera import DEFAULT_EYE, DEFAULT_LOOK_AT, default_camera_pose, look_at
from dvi.errors import InputError


def test_look_at_gives_a_rigid_opencv_pose():
    pose = look_at((2.0, -1.0, 1.5), (0.5, 0.5, 0.5))
    rot = pose[:3, :3]
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    axis = np.array([0.5, 0.5, 0.5]) - np.array([2.0, -1.0, 1.5])
    np.testing.assert_allclose(pose[:3, 2], axis / np.linalg.norm(axis), atol=1e-12)  # z: the optical axis
    assert pose[2, 0] == pytest.approx(0.0, abs=1e-12)  # x (image right) stays horizontal
    assert pose[2, 1] < 0  # y (image down) points down
    np.testing.assert_array_equal(pose[:3, 3], [2.0, -1.0, 1.5])
    np.testing.assert_array_equal(pose[3], [0.0, 0.0, 0.0, 1.0])


def test_look_at_refuses_degenerate_poses():
    with pytest.raises(InputError, match=r"^camera eye and look-at point must differ$"):
        look_at((1.0, 2.0, 3.0), (1.0, 2.0, 3.0))
    with pytest.raises(
        InputError, match=r"^camera must not look straight up or down \(its 'up' is the world z axis\)$"
    ):
        look_at((0.0, 0.0, 2.0), (0.0, 0.0, 0.0))


def test_the_default_pose_looks_from_the_default_eye_at_the_default_point():
    pose = default_camera_pose()
    np.testing.assert_array_equal(pose[:3, 3], DEFAULT_EYE)
    centre = np.asarray(DEFAULT_EYE) + pose[:3, 2] * np.linalg.norm(np.subtract(DEFAULT_LOOK_AT, DEFAULT_EYE))
    np.testing.assert_allclose(centre, DEFAULT_LOOK_AT, atol=1e-12)
