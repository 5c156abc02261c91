import h5py
import numpy as np
import pytest

from dvi.data import schema as S
from dvi.errors import ArtifactError
from tests.data.helpers import small_scenarios, valid_samples


def test_samples_round_trip_bit_exact(tmp_path):
    data = valid_samples()
    S.write_samples(tmp_path / "s.h5", S.Samples(data, 0.05, 7))
    back = S.read_samples(tmp_path / "s.h5")
    assert np.array_equal(back.data, data) and back.obstacle_radius == 0.05 and back.seed == 7
    assert back.q.shape == (50, 7) and back.collision.shape == (50,)


def test_samples_of_wrong_width_are_refused(tmp_path):
    with pytest.raises(ArtifactError, match=r"samples must be \(N, 18\)"):
        S.write_samples(tmp_path / "s.h5", S.Samples(np.zeros((3, 5)), 0.05, 0))


def test_scenarios_round_trip(tmp_path):
    sc = small_scenarios()
    S.write_scenarios(tmp_path / "sc.h5", sc)
    back = S.read_scenarios(tmp_path / "sc.h5")
    for name in S.SCENARIO_DATASETS + S.SCENARIO_ATTRS:
        assert np.array_equal(np.asarray(getattr(back, name)), np.asarray(getattr(sc, name)), equal_nan=True), name
    centres = back.obstacles(0).at(2.0).centres
    assert centres.shape == (1, 3) and np.allclose(centres[0], sc.obstacle_p0[0, 0] + 2 * sc.obstacle_v[0, 0])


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
    with pytest.raises(ArtifactError, match=r"has schema 'dvi.scenarios/1'; expected dvi.samples/1$"):
        S.read_samples(tmp_path / "sc.h5")
