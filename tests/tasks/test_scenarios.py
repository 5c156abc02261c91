from types import SimpleNamespace

import numpy as np
import pytest

from dvi.data.layouts import CAMERA_ATTRS
from dvi.data.schema import Scenarios
from dvi.errors import InputError
from dvi.tasks.scenarios import (
    SIDE_FROM_DEG,
    ScenarioConfig,
    Witness,
    check_witness,
    generate,
    generate_with_witnesses,
    move_time,
    robot_clearance,
    throw_directions,
)
from dvi.tracking.camera import Camera, frame_times
from dvi.tracking.flight import flight_of
from dvi.world.kinematics import catch_point
from dvi.world.limits import A_MAX, Q_READY, V_MAX
from dvi.world.panda import PandaWorld
from dvi.world.workspace import in_reach


@pytest.fixture(scope="module")
def mixed():
    return generate_with_witnesses(ScenarioConfig(kind="mixed", count=8, seed=21))


def test_move_time_respects_the_datasheet_limits():
    q_b = Q_READY + np.array([1.0, 0.2, 0, -0.3, 0, 0, 0])
    total = move_time(Q_READY, q_b)
    w = Witness(np.stack([Q_READY, q_b]), np.array([0.0, 0.0]), total)
    t = np.linspace(0, total, 2001)
    q = w.at(t)
    v = np.diff(q, axis=0) / np.diff(t)[:, None]
    a = np.diff(v, axis=0) / np.diff(t)[1:, None]
    assert (np.abs(v) <= V_MAX * 1.001).all() and (np.abs(a) <= A_MAX * 1.01).all()
    assert np.abs(v[:, 0]).max() == pytest.approx(V_MAX[0], rel=0.01)  # joint 1 is the limiting one
    np.testing.assert_allclose(q[-1], q_b, atol=1e-12)
    assert move_time(Q_READY, Q_READY) == 0.0


def test_a_default_built_scenarios_has_the_generated_camera(mixed):
    """`Scenarios` built without camera arguments (as hand-built test tasks are) gets the camera
    `dvi scenarios` writes, to the bit: pose, intrinsics, resolution, rate, latency and noise."""
    sc, _ = mixed
    bare = Scenarios(**{f: getattr(sc, f) for f in Scenarios.__dataclass_fields__ if f not in CAMERA_ATTRS})
    for name in CAMERA_ATTRS:
        got, want = np.asarray(getattr(bare, name)), np.asarray(getattr(sc, name))
        assert got.dtype == want.dtype and np.array_equal(got, want), name
    np.testing.assert_allclose(sc.camera_pose[:3, 3], [1.5, -3.2, 1.3])  # the eye, m
    assert sc.camera_intrinsics.tolist() == [385.0, 385.0, 320.0, 240.0]


def test_tasks_have_the_contract_layout(mixed):
    sc, _ = mixed
    assert sorted(sc.kind.tolist()) == [0] * 4 + [1] * 4
    s, m = len(sc), sc.obstacle_radius.shape[1]
    assert m == 3 and sc.obstacle_p0.shape == (s, m, 3) and sc.seed.dtype == np.int64
    flying, static = sc.kind == 1, sc.kind == 0
    assert np.isnan(sc.target[flying]).all() and np.isfinite(sc.target[static]).all()
    assert np.isnan(sc.ball_p0[static]).all() and np.isfinite(sc.ball_v0[flying]).all()
    used = ~np.isnan(sc.obstacle_radius)
    assert (used.sum(1) >= 1).all() and (used.sum(1) <= 3).all()
    speed = np.linalg.norm(sc.obstacle_v[used], axis=-1)
    assert ((speed == 0) | ((speed >= 0.05 - 1e-12) & (speed <= 0.3 + 1e-12))).all()
    assert np.all(sc.time_limit[static] == 5.0)
    v0 = np.linalg.norm(sc.ball_v0[flying], axis=1)
    assert ((v0 >= 3) & (v0 <= 6)).all()
    release = np.linalg.norm(sc.ball_p0[flying][:, :2], axis=1)
    assert ((release >= 2) & (release <= 4)).all()
    assert len(set(sc.seed.tolist())) == s


def test_every_task_is_solvable_by_its_witness_checked_with_meshes(mixed):
    """Not assumed: each witness is re-checked with exact pybullet mesh distances every 5 ms."""
    sc, witnesses = mixed
    for i, w in enumerate(witnesses):
        assert check_witness(sc, i, w, exact=True) == [], f"task {i}"
        if sc.kind[i] == 1:  # the catch lies in the window where the ball is reachable
            p = flight_of(sc, i).state(np.array([w.t_catch]))[0][0]
            assert in_reach(p) and w.t_catch <= sc.time_limit[i]
            assert 0.6 - 0.2 < w.t_catch < sc.time_limit[i] + 1e-9


def test_obstacles_clear_the_start_and_the_ball_and_sit_near_the_direct_path(mixed):
    sc, witnesses = mixed
    world = PandaWorld()
    near = []
    for i, w in enumerate(witnesses):
        obstacles = sc.obstacles(i)
        centres, radii = obstacles.centres, obstacles.radii
        world.set_q(sc.start_q[i])
        for c, r in zip(centres, radii):
            assert world.sphere_distance(c, r) > 0
        a, b = catch_point(sc.start_q[i][None])[0], catch_point(w.q[-1][None])[0]
        if sc.kind[i] == 1:
            tt = np.arange(0, sc.time_limit[i], 0.01)
            path = flight_of(sc, i).state(tt)[0]
            for t in tt[::5]:
                c, r = obstacles.at(t).centres, radii
                d = np.linalg.norm(c[:, None] - path[None], axis=-1).min(axis=1)
                assert (d >= sc.ball_radius + r).all()
        # distance from the start-goal segment at the time it was aimed
        for c in obstacles.at(0.5 * (w.t[-1] + w.arrival())).centres:
            s = np.clip((c - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
            near.append(np.linalg.norm(a + s * (b - a) - c))
    world.close()
    # placed within 0.15 m of the line to the first candidate goal; the kept witness may aim a little elsewhere
    assert np.median(near) <= 0.15 and max(near) <= 0.3


def test_generation_is_deterministic_and_per_task():
    a = generate(ScenarioConfig(kind="flying", count=2, seed=4, obstacles=(1, 1)))
    b = generate(ScenarioConfig(kind="flying", count=3, seed=4, obstacles=(1, 1)))
    np.testing.assert_array_equal(a.ball_v0, b.ball_v0[:2])
    np.testing.assert_array_equal(a.obstacle_p0, b.obstacle_p0[:2])
    np.testing.assert_array_equal(a.seed, b.seed[:2])


def test_a_sabotaged_witness_is_caught(mixed):
    sc, witnesses = mixed
    i = int(np.flatnonzero(sc.kind == 1)[0])
    w = witnesses[i]
    late = Witness(w.q, w.t + 0.5, w.t_catch)
    assert any("arrives" in p for p in check_witness(sc, i, late))
    blocked = Witness(w.q, w.t, w.t_catch)
    sc2 = type(sc)(**{**sc.__dict__, "obstacle_p0": sc.obstacle_p0.copy(), "obstacle_v": np.zeros_like(sc.obstacle_v)})
    sc2.obstacle_p0[i, 0] = catch_point(w.q[-1][None])[0]  # an obstacle right on the catch pose
    assert any("obstacle" in p for p in check_witness(sc2, i, blocked, exact=True))


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"kind": "juggle"}, "unknown scenario kind 'juggle'; valid: static, flying, mixed"),
        ({"count": 0}, "--count must be a positive whole number, got 0"),
        ({"obstacles": (3, 1)}, "obstacle count range must satisfy 0 <= min <= max <= 8, got 3,1"),
        ({"ball_speed": (6.0, 3.0)}, "--ball-speed (m/s) must be a range"),
        (
            {"camera_eye": (1.0, 0.0, 2.0), "camera_look_at": (1.0, 0.0, 0.0)},
            "camera must not look straight up or down",
        ),
    ],
)
def test_bad_configs_are_refused(kw, message):
    with pytest.raises(InputError) as exc:
        ScenarioConfig(**kw)
    assert str(exc.value).startswith(message)


def test_an_impossible_difficulty_fails_clearly():
    with pytest.raises(InputError, match="could not generate a solvable flying task in 3 tries"):
        generate(ScenarioConfig(kind="flying", count=1, reaction_time=1.0, flight_time=(0.6, 0.7), max_tries=3))


@pytest.mark.parametrize(
    "kw, message",
    [
        (
            {"flight_time": (0.05, 0.06)},
            "no throw can reach the arm: from 2-4 m away with a 0.05-0.06 s flight a "
            "throw needs 18.8-102.2 m/s (drag aside), outside --ball-speed 3,6",
        ),
        (
            {"throw_distance": (100.0, 200.0)},
            "--throw-distance (m) must be at most 10 (a throw that can reach the arm), got max 200",
        ),
        ({"throw_distance": (6.5, 7.0)}, "no throw can reach the arm: from 6.5-7 m away"),
        (
            {"count": 10**12},
            "--count must be at most 10,000 (each task is checked solvable, about 0.15 s a task "
            "on 2 cores), got 1,000,000,000,000",
        ),
        ({"seed": -1}, "--seed must be a whole number from 0 to 4294967295 (2**32 - 1), got -1"),
    ],
)
def test_throws_that_cannot_exist_and_absurd_sizes_are_refused_up_front(kw, message):
    with pytest.raises(InputError) as exc:
        ScenarioConfig(kind="flying", **{"count": 1, **kw})
    assert str(exc.value).startswith(message)


def test_blocking_tasks_block_the_straight_motion_and_stay_feasible():
    cfg = ScenarioConfig(kind="mixed", count=6, seed=3, blocking=True, static_time_limit=3.0, side_fraction=0.5)
    sc, witnesses = generate_with_witnesses(cfg)
    assert np.allclose(sc.time_limit[sc.kind == 0], 3.0)
    late_seen = 0.0
    for i, w in enumerate(witnesses):
        used = ~np.isnan(sc.obstacle_radius[i])
        p0, v, r = sc.obstacle_p0[i][used], sc.obstacle_v[i][used], sc.obstacle_radius[i][used]
        assert np.linalg.norm(v[0]) > 0  # the blocking obstacle moves across the way
        times = np.arange(0.0, float(sc.time_limit[i]), 0.01)
        q = w.at(times)
        # the obstacle-blind straight motion (the witness) runs into obstacle 0 ...
        assert robot_clearance(q, times, p0[:1], v[:1], r[:1], 0.0) < 0
        # ... while every obstacle leaves the start configuration alone throughout the task
        assert robot_clearance(np.repeat(w.q[:1], len(times), 0), times, p0, v, r, 0.02) >= 0.02
        assert w.arrival() <= w.t_catch + 1e-9 <= float(sc.time_limit[i]) + 1e-9
        assert check_witness(sc, i, w, obstacles=False) == []
        if sc.kind[i] == 1:  # the witness leaves reaction_time after the camera first sees the ball
            frames = frame_times(sc, i)
            seen = Camera.of(sc).first_seen(frames, flight_of(sc, i).state(frames)[0])
            assert w.t[1] >= seen + cfg.reaction_time - 1e-9
            late_seen = max(late_seen, seen)
    assert late_seen > 0  # (seeded) one throw starts outside the camera's view, so the rule above is exercised
    azimuth = np.degrees(np.abs(np.arctan2(sc.ball_p0[sc.kind == 1, 1], sc.ball_p0[sc.kind == 1, 0])))
    assert len(azimuth) == 3 and ((azimuth <= 25) | ((azimuth >= 60) & (azimuth <= 100))).all()
    assert (azimuth >= 60).any()  # side throws are there (seeded)


def test_blocking_needs_an_obstacle():
    with pytest.raises(InputError, match="--blocking needs at least one obstacle per task"):
        ScenarioConfig(blocking=True, obstacles=(0, 0))


def test_throw_directions_follow_the_release_azimuth():
    az = np.radians([0.0, 30.0, -44.0, 46.0, -90.0, 120.0, 0.0])
    p0 = np.stack([3 * np.cos(az), 3 * np.sin(az), np.ones(7)], axis=1)
    p0[-1] = np.nan  # a static task has no release point
    sc = SimpleNamespace(ball_p0=p0, kind=np.array([1, 1, 1, 1, 1, 1, 0]))
    assert SIDE_FROM_DEG == 45.0
    assert throw_directions(sc).tolist() == ["front", "front", "front", "side", "side", "side", ""]
    # The generator's side throws are 'side', its front ones 'front'.
    cfg = ScenarioConfig(kind="flying", count=6, seed=3, side_fraction=0.5)
    generated = generate(cfg)
    az = np.degrees(np.abs(np.arctan2(generated.ball_p0[:, 1], generated.ball_p0[:, 0])))
    want = np.where(az >= cfg.side_azimuth_deg[0], "side", "front")
    assert set(want) == {"front", "side"}
    assert (az <= cfg.throw_azimuth_deg + 1e-9).sum() + (az >= cfg.side_azimuth_deg[0]).sum() == 6
    assert throw_directions(generated).tolist() == want.tolist()
