import h5py
import numpy as np
import pytest

from dvi.data import schema as S
from dvi.errors import ArtifactError
from tests.data.helpers import (
    BOX_QUAT,
    BOX_SIZE,
    CYLINDER_QUAT,
    CYLINDER_SIZE,
    GOAL_Q,
    small_scenarios,
    solid_scenarios,
    valid_samples,
    write_scenarios_v1,
)


def test_samples_round_trip_bit_exact(tmp_path):
    data = valid_samples()
    S.write_samples(tmp_path / "s.h5", S.Samples(data, 0.05, 7))
    back = S.read_samples(tmp_path / "s.h5")
    assert np.array_equal(back.data, data) and back.obstacle_radius == 0.05 and back.seed == 7
    assert back.q.shape == (50, 7) and back.collision.shape == (50,)


def test_samples_of_wrong_width_are_refused(tmp_path):
    with pytest.raises(ArtifactError, match=r"samples must be \(N, 18\)"):
        S.write_samples(tmp_path / "s.h5", S.Samples(np.zeros((3, 5)), 0.05, 0))


def _same(a: S.Scenarios, b: S.Scenarios) -> None:
    """Every field of a and b equal (NaN where NaN), with the same dtype kind."""
    for name in S.TASK_FIELDS + S.SCENARIO_ATTRS:
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert x.dtype.kind == y.dtype.kind, name
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name


def test_scenarios_round_trip(tmp_path):
    sc = small_scenarios()
    S.write_scenarios(tmp_path / "sc.h5", sc)
    back = S.read_scenarios(tmp_path / "sc.h5")
    _same(back, sc)
    centres = back.obstacles(0).at(2.0).centres
    assert centres.shape == (1, 3) and np.allclose(centres[0], sc.obstacle_p0[0, 0] + 2 * sc.obstacle_v[0, 0])


def test_spheres_given_by_radius_get_the_contract_shape_arrays():
    sc = small_scenarios()
    assert sc.obstacle_shape.tolist() == [[0, -1], [0, 0], [-1, -1]] and sc.obstacle_shape.dtype == np.int8
    assert sc.obstacle_size[1, 1].tolist() == [0.08] * 3 and np.isnan(sc.obstacle_size[0, 1]).all()
    assert sc.obstacle_quat[0, 0].tolist() == [0, 0, 0, 1] and np.isnan(sc.obstacle_quat[2]).all()
    assert sc.occupied.tolist() == [[True, False], [True, True], [False, False]]
    assert np.isnan(sc.goal_q).all() and sc.goal_q.shape == (3, 7) and sc.task_name.tolist() == ["", "", ""]
    assert sc.goal_tolerance == 0.01


def test_scenarios_v2_file_holds_exactly_the_contract_datasets(tmp_path):
    S.write_scenarios(tmp_path / "sc.h5", solid_scenarios())
    S.write_scenarios(tmp_path / "plain.h5", small_scenarios())
    with h5py.File(tmp_path / "sc.h5") as f, h5py.File(tmp_path / "plain.h5") as g:
        assert f.attrs["schema"] == "dvi.scenarios/2" and f.attrs["goal_tolerance"] == 0.02
        assert sorted(f) == sorted([*S.SCENARIO_DATASETS, "task_name"])
        assert sorted(g) == sorted(S.SCENARIO_DATASETS)  # no task names: no dataset
        assert "obstacle_radius" not in f and "goal_tolerance" in g.attrs
        assert f["obstacle_shape"].dtype == np.int8 and f["kind"].dtype == np.int8
        assert f["obstacle_shape"][()].tolist() == [[0, 1], [0, 2], [-1, -1]]
        assert f["task_name"].asstr()[()].tolist() == ["bookshelf_small_panda/0041", "", "tâche/7"]
        assert np.array_equal(f["goal_q"][2], GOAL_Q) and np.isnan(f["goal_q"][:2]).all()


def test_boxes_cylinders_joint_goals_and_names_round_trip(tmp_path):
    sc = solid_scenarios()
    S.write_scenarios(tmp_path / "sc.h5", sc)
    back = S.read_scenarios(tmp_path / "sc.h5")
    _same(back, sc)
    assert back.kind.tolist() == [0, 1, 2] and back.goal_tolerance == 0.02
    assert np.array_equal(back.obstacle_size[0, 1], BOX_SIZE) and np.array_equal(
        back.obstacle_quat[1, 1], CYLINDER_QUAT
    )
    # obstacle_radius is the bounding radius: a sphere's radius, a box's half-diagonal, a cylinder's rim corner
    assert back.obstacle_radius[0].tolist() == [0.1, float(np.linalg.norm(BOX_SIZE))]
    assert back.obstacle_radius[1].tolist() == [0.05, float(np.hypot(CYLINDER_SIZE[0], CYLINDER_SIZE[2]))]
    assert np.isnan(back.obstacle_radius[2]).all() and back.task_name.tolist()[2] == "tâche/7"


def test_a_tasks_obstacles_carry_their_shapes(tmp_path):
    from dvi.world.obstacles import BOX, SPHERE

    sc = solid_scenarios()
    obs = sc.obstacles(0)
    assert obs.shapes.tolist() == [SPHERE, BOX] and np.array_equal(obs.sizes[1], BOX_SIZE)
    assert np.array_equal(obs.quats[1], BOX_QUAT) and np.array_equal(obs.radii, sc.obstacle_radius[0])
    assert len(sc.obstacles(2)) == 0


def test_a_v1_file_reads_as_the_same_spheres(tmp_path):
    sc = small_scenarios()
    write_scenarios_v1(tmp_path / "old.h5", sc)
    back = S.read_scenarios(tmp_path / "old.h5")
    _same(back, sc)
    assert back.goal_tolerance == S.GOAL_TOLERANCE and back.obstacle_shape.tolist() == [[0, -1], [0, 0], [-1, -1]]
    assert np.array_equal(back.obstacles(1).radii, [0.05, 0.08])


def test_shape_arrays_holding_only_spheres_follow_new_radii():
    """A copy of a task's fields with other radii (or more tasks) rebuilds the sphere-only shape arrays."""
    sc = small_scenarios()
    radius = np.array([[0.2, 0.3], [np.nan, 0.1], [0.4, np.nan]])
    copy = S.Scenarios(**{**sc.__dict__, "obstacle_radius": radius})
    assert copy.obstacle_shape.tolist() == [[0, 0], [-1, 0], [0, -1]] and copy.obstacle_size[2, 0].tolist() == [0.4] * 3
    one = small_scenarios(s=1)
    many = {k: np.repeat(v, 4, axis=0) for k, v in one.__dict__.items() if k in ("kind", "obstacle_radius", "seed")}
    grown = S.Scenarios(**{**one.__dict__, **many})
    assert grown.obstacle_shape.shape == (4, 2) and grown.goal_q.shape == (4, 7) and grown.task_name.shape == (4,)


def test_radii_that_disagree_with_boxes_are_refused():
    sc = solid_scenarios()
    with pytest.raises(ValueError, match="obstacle_radius differs from the bounding radii"):
        S.Scenarios(**{**sc.__dict__, "obstacle_radius": np.full((3, 2), 0.1)})
    again = S.Scenarios(**sc.__dict__)  # its own (derived) radii agree
    assert np.array_equal(again.obstacle_radius, sc.obstacle_radius, equal_nan=True)


def test_embedding_round_trip(tmp_path):
    z = np.random.default_rng(0).normal(size=(10, 2)).astype(np.float32)
    emb = S.Embedding(z, np.zeros(10, np.float32), z_logvar=z * 0, model="m.h5", quality={"knn": 0.97})
    S.write_embedding(tmp_path / "e.h5", emb)
    back = S.read_embedding(tmp_path / "e.h5")
    assert np.array_equal(back.z, z) and back.latent_dim == 2 and back.quality == {"knn": 0.97}


def test_plan_round_trips(tmp_path):
    p = S.PlanRecord(np.zeros((4, 7)), np.arange(4.0), True, 1.5)
    S.write_plan(tmp_path / "p.h5", p)
    back = S.read_plan(tmp_path / "p.h5")
    assert back.success and back.plan_ms == 1.5 and back.q.shape == (4, 7)
    S.write_plan_batch(tmp_path / "b.h5", {2: p}, n_tasks=3)
    batch = S.read_plan(tmp_path / "b.h5")
    assert list(batch) == [2] and batch[2].success


def test_tracks_round_trip(tmp_path):
    la = np.array([0.1, 0.2, 0.3, 0.5])
    tr = S.Track(np.arange(5.0), np.ones((5, 3)), np.ones((5, 4, 3)))
    S.write_tracks(tmp_path / "t.h5", la, {"ekf": {1: tr}})
    la2, back = S.read_tracks(tmp_path / "t.h5")
    assert np.array_equal(la, la2) and np.array_equal(back["ekf"][1].p_pred, tr.p_pred)


def test_evaluation_round_trip(tmp_path):
    sc = tmp_path / "sc.h5"
    S.write_scenarios(sc, small_scenarios())
    r = S.MethodResult(
        success=np.array([True, False, True]),
        collided=np.zeros(3, bool),
        catch_time=np.array([1.0, np.nan, 0.5]),
        min_clearance=np.array([0.1, 0.2, 0.3]),
        replans=np.array([1, 2, 3]),
        plan_ms=np.array([1.0, 2.0]),
        plan_episode=np.array([0, 2]),
        episodes={0: (np.arange(3) / 100, np.zeros((3, 7)))},
        attrs={"planner": "latent"},
        extra={"failure_reason": np.array(["", "timeout", ""])},
    )
    S.write_evaluation(tmp_path / "ev.h5", sc, {"dvae": r})
    attrs, back = S.read_evaluation(tmp_path / "ev.h5")
    assert attrs["schema"] == S.EVALUATION and len(attrs["scenarios_sha256"]) == 64
    got = back["dvae"]
    assert np.array_equal(got.success, r.success) and got.attrs["planner"] == "latent"
    assert list(got.failure_reason) == ["", "timeout", ""]
    assert got.episodes[0][1].shape == (3, 7)


def test_validate_names_each_schemas_missing_attribute_or_dataset(tmp_path):
    for name, spec in S.SCHEMAS.items():
        required = [("attribute", a) for a in spec.attrs] + [("dataset", d) for d in spec.datasets]
        assert required, name  # a schema that requires nothing would accept any file
        for skip in [None, *required]:
            path = tmp_path / "f.h5"
            with h5py.File(path, "w") as f:
                for what, key in required:
                    if (what, key) == skip:
                        continue
                    if what == "attribute":
                        f.attrs[key] = 0
                    else:
                        f.create_dataset(key, data=[0])
            with h5py.File(path, "r") as f:
                if skip is None:
                    S.validate(f, name)  # everything there: accepted
                else:
                    with pytest.raises(ArtifactError, match=rf"\({name}\) lacks the {skip[0]} '{skip[1]}'$"):
                        S.validate(f, name)
    with (
        h5py.File(tmp_path / "f.h5", "r") as f,
        pytest.raises(ArtifactError, match=r"unknown schema 'dvi.x/1'; known: "),
    ):
        S.validate(f, "dvi.x/1")


def test_a_reader_refuses_another_kind_of_artifact(tmp_path):
    S.write_scenarios(tmp_path / "sc.h5", small_scenarios())
    with pytest.raises(ArtifactError, match=r"has schema 'dvi.scenarios/2'; expected dvi.samples/1$"):
        S.read_samples(tmp_path / "sc.h5")


def test_a_scenarios_file_of_another_version_names_both_read(tmp_path):
    S.write_scenarios(tmp_path / "sc.h5", small_scenarios())
    with h5py.File(tmp_path / "sc.h5", "r+") as f:
        f.attrs["schema"] = "dvi.scenarios/3"
    with pytest.raises(ArtifactError) as exc:
        S.read_scenarios(tmp_path / "sc.h5")
    assert str(exc.value) == (
        f"{tmp_path / 'sc.h5'} has schema 'dvi.scenarios/3'; expected dvi.scenarios/2 or dvi.scenarios/1"
    )
