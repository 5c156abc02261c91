"""The render camera's view matrix is built from the shared `look_at`; it must equal, to the bit, the
OpenGL look-at formula it replaced, so the rendered pictures stay the same."""

import numpy as np
import pytest

from dvi.evaluation.render import Camera


def _opengl_view(eye, target, up):
    """The render camera's former view matrix (as pybullet's `computeViewMatrix`), kept here as the reference."""
    f = target - eye
    f = f / np.linalg.norm(f)
    s = np.cross(f, up)
    s = s / np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


@pytest.mark.parametrize(
    ("eye", "target", "up"),
    [
        ((1.8, -1.2, 1.1), (0.3, 0.1, 0.4), (0.0, 0.0, 1.0)),
        ((-2.5, 3.0, 0.2), (0.5, -0.4, 0.9), (0.0, 0.0, 1.0)),
        ((0.1, 0.0, 4.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),  # nearly straight down
        ((2.0, 2.0, 2.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)),  # another up axis
    ],
)
def test_view_equals_the_opengl_look_at_formula(eye, target, up):
    eye, target = np.array(eye), np.array(target)
    cam = Camera(eye, target, 50.0, 320, 240, up=up)
    assert np.array_equal(cam.view, _opengl_view(eye, target, up))
