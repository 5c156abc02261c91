"""The tuning rule, the tuning criterion (the D `dvi track` reports) and the tuned defaults (issue 15)."""

from __future__ import annotations

import numpy as np
import pytest

from dvi.errors import InputError
from dvi.tracking.estimators import DEFAULTS, make_estimator
from dvi.tracking.track import COMPARED, TrackConfig, run_tracking
from dvi.tuning import Grid, one_se_choice, run_grid
from dvi.tuning.estimators import CHECK_SEEDS, GRIDS, TUNE_SEEDS, ThrowSet, dev_throws, per_throw_d, tune_estimator


def test_one_standard_error_rule_takes_the_first_candidate_within_noise_of_the_best():
    base = np.random.default_rng(0).uniform(1.0, 2.0, 100)  # mean about 1.5
    alt = np.array([1.0, -1.0] * 50)
    scores = [base + 0.5, base + 0.01, base + 0.05 * alt + 0.001, base, base + 0.3]
    choice, best, mean, se, tied = one_se_choice(scores)
    assert best == 3 and choice == 2  # 2: 0.001 worse, one standard error 0.005; 1: 0.01 worse, always
    assert tied.tolist() == [False, False, True, True, False]
    assert se[best] == 0 and se[2] == pytest.approx(0.05 / np.sqrt(99), rel=1e-3)
    assert mean[best] == pytest.approx(np.mean(base))
    # the 1% floor: a consistent difference below 1% of the best mean is a tie too
    choice, best, _, _, tied = one_se_choice(scores, rel_tol=0.01)
    assert (choice, best) == (1, 3) and tied.tolist() == [False, True, True, True, False]
    # higher is better (e.g. catches per task): the same rule mirrored
    assert one_se_choice([-x for x in scores], higher_is_better=True)[:2] == (2, 3)
    # identical candidates: the first in the grid's order wins
    assert one_se_choice([base, base, base])[0] == 0


def test_run_grid_scores_candidates_and_references_in_order():
    grid = Grid("toy", ({"a": 3}, {"a": 2}, {"a": 1}), order="larger a first", references=(("a=0", {"a": 0}),))
    seen = []

    base = np.linspace(0.0, 1.0, 10)
    wobble = np.array([0.01, -0.01] * 5) + 0.001  # worse on average, well within its noise

    def score(params):
        seen.append(params["a"])
        return {3: base + wobble, 2: base, 1: base + 1.0, 0: base - 5.0}[params["a"]]

    r = run_grid(grid, score)
    assert seen == [3, 2, 1, 0]
    assert r.chosen == {"a": 3} and r.best == 1  # the reference (a=0) is better but never chosen
    assert [row[3] for row in r.rows()] == ["chosen", "best", ""]
    assert len(r.reference_scores) == 1
    with pytest.raises(InputError, match="no candidates"):
        Grid("empty", (), order="")


def test_the_criterion_is_the_D_that_dvi_track_reports(throws):
    """One estimator scored alone gives the D `dvi track` prints with all four compared (same frames)."""
    full = run_tracking(throws, TrackConfig(estimators=COMPARED))
    h = list(full.lookahead).index(0.3)
    ts = ThrowSet([throws])
    for name in COMPARED:
        d = per_throw_d(name, {}, ts)
        assert d.shape == (len(throws.kind),) and np.all(np.isfinite(d))
        assert np.mean(d) == pytest.approx(full.D[name][h], rel=1e-12), name
        np.testing.assert_allclose(d, [full.D_task[name][i][h] for i in range(len(throws.kind))], rtol=1e-12)


def test_every_grid_builds_its_estimators_and_holds_the_defaults(throws):
    for name, grid in GRIDS.items():
        assert DEFAULTS[name] in grid.candidates, name
        for params in grid.candidates + tuple(p for _, p in grid.references):
            est = make_estimator(name, throws, 0, **params)
            for key, value in params.items():
                assert est.params[key] == value
    assert not set(TUNE_SEEDS) & set(CHECK_SEEDS)


def test_evaluation_seeds_are_refused():
    with pytest.raises(InputError, match="seed 4242 is an evaluation seed; tune on dev seeds only"):
        dev_throws([5, 4242], count=1)
    with pytest.raises(InputError, match="no grid for estimator 'oracle'"):
        tune_estimator("oracle", ThrowSet([]))


@pytest.mark.slow
def test_the_defaults_are_what_the_tuning_picks_on_the_dev_throws():
    """`benchmarks/tune.py` in a test: the 200 dev throws of seeds 5-9 choose every default (~4 min)."""
    throws = ThrowSet(dev_throws(TUNE_SEEDS))
    for name in GRIDS:
        assert tune_estimator(name, throws).chosen == DEFAULTS[name], name
