"""The cost bounds that calibration holds to its target: the confidence bound of the mean, and the
prediction bound of the mean over a fresh test set (``predict``), checked by their definitions and by
how often a simulated test set breaks them."""

from __future__ import annotations

import math
from statistics import NormalDist, stdev

import numpy as np
import pytest

from learnheur import make
from learnheur.experiments.calibrate import calibrate_inflation, cost_ratio_bound


def test_bounds_follow_their_formulas():
    ratios = [1.0, 1.0, 1.05, 1.2, 1.0, 1.1, 1.0]
    n, z = len(ratios), NormalDist().inv_cdf(0.9)
    mean, sd = sum(ratios) / n, stdev(ratios)
    assert cost_ratio_bound(ratios, None) == pytest.approx((mean, sd / math.sqrt(n), mean))
    _, se, conf = cost_ratio_bound(ratios, 0.9)
    assert se == pytest.approx(sd / math.sqrt(n)) and conf == pytest.approx(mean + z * sd / math.sqrt(n))
    _, se_p, pred = cost_ratio_bound(ratios, 0.9, predict=100)
    assert se_p == se  # the reported error is the held-out mean's either way
    assert pred == pytest.approx(mean + z * sd * math.sqrt(1 / n + 1 / 100))
    assert pred > conf
    # A very large test set's mean is the true mean: the prediction bound falls to the confidence one.
    assert cost_ratio_bound(ratios, 0.9, predict=10**12)[2] == pytest.approx(conf)
    assert cost_ratio_bound([1.0] * 5, 0.9, predict=3) == (1.0, 0.0, 1.0)


def _exceedances(draw, trials=3000, n=200, m=100, method="normal"):
    """How often the mean of a fresh test set of ``m`` exceeds the 90 % confidence bound and the
    90 % prediction bound of ``n`` held-out ratios."""
    over_conf = over_pred = 0
    for _ in range(trials):
        held, test = draw(n).tolist(), draw(m)
        over_conf += test.mean() > cost_ratio_bound(held, 0.9, method=method)[2]
        over_pred += test.mean() > cost_ratio_bound(held, 0.9, predict=m, method=method)[2]
    return over_conf / trials, over_pred / trials


def _skewed(rng):
    """Ratios like calibration's: 85 % optimal paths, the rest longer by an exponential tail (mean
    cost 1.0075)."""
    return lambda size: 1.0 + (rng.random(size) < 0.15) * rng.exponential(0.05, size)


def test_prediction_bound_holds_a_fresh_test_mean_at_its_level():
    """Normal ratios: the test mean exceeds the 90 % prediction bound 10 % of the time, and the 90 %
    confidence bound (which leaves out the test set's own noise) about 22 % of the time."""
    rng = np.random.default_rng(0)
    conf, pred = _exceedances(lambda size: rng.normal(1.01, 0.02, size))
    assert 0.08 < pred < 0.12
    assert 0.20 < conf < 0.28


def test_prediction_bound_on_skewed_ratios():
    """Ratios like calibration's (most paths optimal, a tail of longer ones) are skewed, and the
    normal approximation then covers less than its level: a nominal 90 % prediction bound is
    exceeded about 14 % of the time (the docstring of ``cost_ratio_bound`` says so), still far less
    often than the confidence bound."""
    conf, pred = _exceedances(_skewed(np.random.default_rng(0)))
    assert 0.10 < pred < 0.18
    assert conf > 1.7 * pred


def test_the_studentized_bootstrap_keeps_its_level_on_skewed_ratios():
    """``method="bootstrap-t"``: on the same skewed ratios the 90 % prediction bound is exceeded
    about 10 % of the time, clearly less often than the normal one, and the 90 % confidence bound
    falls below the true mean about 10 % of the time."""
    trials = 600
    _, pred_normal = _exceedances(_skewed(np.random.default_rng(1)), trials=trials)
    _, pred_boot = _exceedances(_skewed(np.random.default_rng(1)), trials=trials, method="bootstrap-t")
    assert 0.06 < pred_boot < 0.14 and pred_boot < pred_normal - 0.02
    draw, below = _skewed(np.random.default_rng(2)), 0
    for _ in range(trials):
        below += cost_ratio_bound(draw(200).tolist(), 0.9, method="bootstrap-t")[2] < 1.0075
    assert 0.06 < below / trials < 0.14


def test_the_bootstrap_matches_the_normal_bound_on_normal_ratios_and_is_a_function_of_them():
    ratios = np.random.default_rng(3).normal(1.01, 0.02, 300).tolist()
    for predict in (None, 100):
        normal = cost_ratio_bound(ratios, 0.9, predict)
        boot = cost_ratio_bound(ratios, 0.9, predict, method="bootstrap-t")
        assert boot[:2] == normal[:2]
        assert boot[2] == pytest.approx(normal[2], abs=0.15 * (normal[2] - normal[0]))
        assert cost_ratio_bound(list(ratios), 0.9, predict, method="bootstrap-t") == boot  # fixed seed
    assert cost_ratio_bound([1.0] * 50, 0.95, 100, method="bootstrap-t") == (1.0, 0.0, 1.0)
    # a tail of one path: the bootstrap is the careful one
    one = [1.1] + [1.0] * 199
    assert cost_ratio_bound(one, 0.95, 100, method="bootstrap-t")[2] > cost_ratio_bound(one, 0.95, 100)[2]
    with pytest.raises(ValueError, match="method must be one of normal, bootstrap-t"):
        cost_ratio_bound(ratios, 0.9, method="t")


def test_predict_is_checked_before_any_search(tmp_path):
    grid = make("GridWorld-v0", size=8)
    with pytest.raises(ValueError, match="predict needs a confidence"):
        calibrate_inflation(grid, tmp_path / "no-run", predict=100, scenarios=1, progress=False)
    with pytest.raises(ValueError, match="bound_method must be one of normal, bootstrap-t"):
        calibrate_inflation(grid, tmp_path / "no-run", bound_method="exact", scenarios=1, progress=False)
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="predict must be a number of problems"):
            calibrate_inflation(
                grid, tmp_path / "no-run", confidence=0.9, predict=bad, scenarios=1, progress=False
            )
