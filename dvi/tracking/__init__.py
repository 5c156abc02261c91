"""Ball tracking: flight model, RGB-D camera, EKF and baseline estimators.

The control loop uses one interface: `make_estimator(name, scenarios, task)` -> `Estimator`
(reset / update(frame) / ready / position / predict(t)), fed by `camera_frames(scenarios, task)`;
`ball_state(scenarios, task, t)` is the true flight.

The names below load on first use, so that `dvi.tracking.camera` (the camera defaults the task options
need) does not pull in the estimators and filterpy.
"""

import importlib

_HOME = {
    "Camera": "camera",
    "Frame": "camera",
    "camera_frames": "camera",
    "ESTIMATORS": "estimators",
    "Estimator": "estimators",
    "make_estimator": "estimators",
    "predicted_crossing": "estimators",
    "ball_state": "flight",
}

__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name not in _HOME:
        raise AttributeError(f"module 'dvi.tracking' has no attribute {name!r}")
    return getattr(importlib.import_module(f"dvi.tracking.{_HOME[name]}"), name)
