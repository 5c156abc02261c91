"""Ball tracking: flight model, RGB-D camera, EKF and baseline estimators, benchmark scenarios.

The control loop uses one interface: `make_estimator(name, scenarios, task)` -> `Estimator`
(reset / update(frame) / ready / position / predict(t)), fed by `camera_frames(scenarios, task)`;
`ball_state(scenarios, task, t)` is the true flight.
"""

from dvi.tracking.camera import Camera, Frame, camera_frames
from dvi.tracking.estimators import ESTIMATORS, Estimator, make_estimator, predicted_crossing
from dvi.tracking.flight import ball_state

__all__ = [
    "ESTIMATORS", "Camera", "Estimator", "Frame", "ball_state", "camera_frames", "make_estimator",
    "predicted_crossing",
]  # fmt: skip
