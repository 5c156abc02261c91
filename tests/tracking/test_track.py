from dataclasses import replace

import numpy as np
import pytest

from dvi.data.camera import look_at
from dvi.errors import InputError
from dvi.tasks.scenarios import ScenarioConfig, generate
from dvi.tracking.track import TrackConfig, run_tracking, validate_scenarios


@pytest.fixture(scope="module")
def unseen():
    """Throws from a seed used nowhere else in development (obstacles do not matter to tracking)."""
    return generate(ScenarioConfig(kind="flying", count=12, seed=2024, obstacles=(0, 0)))


def test_ekf_beats_every_baseline_on_unseen_throws(unseen):
    result = run_tracking(unseen, TrackConfig())
    h = list(result.lookahead).index(0.3)
    ekf = result.err["ekf"][h]
    for name in ("ols", "poly", "bspline"):
        assert ekf < result.err[name][h], name
        assert result.D["ekf"][h] < result.D[name][h], name
    assert result.err["bspline"][h] >= 2 * ekf
    assert ekf < 0.1  # m, 0.3 s ahead
    assert result.frames_scored > 200


def test_tracks_have_the_contract_shapes(unseen):
    result = run_tracking(unseen, TrackConfig(estimators=("ekf", "oracle"), lookahead=(0.1, 0.3)))
    for name in ("ekf", "oracle"):
        assert sorted(result.tracks[name]) == list(range(len(unseen)))
        tr = result.tracks[name][0]
        assert tr.p_est.shape == (len(tr.t), 3) and tr.p_pred.shape == (len(tr.t), 2, 3)
        assert np.all(np.diff(tr.t) > 0)
    assert result.err["oracle"].max() < 1e-9


def test_ball_behind_the_camera_for_the_whole_flight_is_refused(unseen):
    away = replace(unseen, camera_pose=look_at((1.6, -2.6, 1.2), (1.6, -6.0, 1.2)))
    with pytest.raises(
        InputError, match=r"^task 0: the ball is behind the camera for its whole flight; nothing to track$"
    ):
        validate_scenarios(away)


def test_non_finite_values_are_refused(unseen):
    v0 = unseen.ball_v0.copy()
    v0[3, 1] = np.inf
    with pytest.raises(InputError, match=r"^task 3: a flying task needs a finite ball_p0 and ball_v0$"):
        validate_scenarios(replace(unseen, ball_v0=v0))
    with pytest.raises(InputError, match="camera attributes must be finite"):
        validate_scenarios(replace(unseen, camera_latency=np.nan))


def test_bad_track_configs_are_refused():
    with pytest.raises(InputError, match=r"^unknown estimator 'lstm'; valid: ekf, ols, poly, bspline, oracle, all$"):
        TrackConfig(estimators=("lstm",))
    with pytest.raises(InputError, match="lookahead times must be in"):
        TrackConfig(lookahead=(-0.1,))
