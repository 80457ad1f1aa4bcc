"""The Wilson score interval of a rate measured on a few scenes (ttlib.eval.rates)."""
import math

import numpy as np
import pytest

from ttlib.eval.rates import difference_interval, paired_sign_test, rate_with_interval, wilson_interval


def test_wilson_interval_known_values_and_edges():
    lo, hi = wilson_interval(9, 16)          # 0.5625: by hand from the formula, z = 1.96
    assert lo == pytest.approx(0.3318, abs=1e-4) and hi == pytest.approx(0.7690, abs=1e-4)
    assert lo < 9 / 16 < hi
    lo0, hi0 = wilson_interval(0, 16)        # never empty, never below 0
    assert lo0 == 0.0 and 0.15 < hi0 < 0.25
    lon, hin = wilson_interval(16, 16)
    assert hin == 1.0 and 0.75 < lon < 0.85
    # symmetric in successes and failures
    a, b = wilson_interval(3, 20)
    c, d = wilson_interval(17, 20)
    assert a == pytest.approx(1 - d) and b == pytest.approx(1 - c)


def test_wilson_interval_narrows_with_more_scenes_and_wider_z():
    w16 = (lambda lh: lh[1] - lh[0])(wilson_interval(8, 16))
    w64 = (lambda lh: lh[1] - lh[0])(wilson_interval(32, 64))
    assert w64 < w16 and w64 == pytest.approx(w16 / 2, rel=0.15)   # ~1 / sqrt(n)
    lo1, hi1 = wilson_interval(8, 16, z=1.0)
    lo2, hi2 = wilson_interval(8, 16, z=2.58)
    assert lo2 < lo1 < 0.5 < hi1 < hi2
    assert math.isclose(sum(wilson_interval(8, 16)), 1.0)          # p = 0.5: centred


def test_rate_with_interval_text():
    assert rate_with_interval(12, 32) == "0.38 [0.23, 0.55] (12 / 32)"


@pytest.mark.parametrize("k, n", [(-1, 4), (5, 4), (1, 0), (1.5, 4), (True, 4)])
def test_wilson_interval_bad_counts(k, n):
    with pytest.raises(ValueError, match="k"):
        wilson_interval(k, n)


def test_wilson_interval_bad_z():
    with pytest.raises(ValueError, match="z"):
        wilson_interval(1, 4, z=0)


def test_difference_interval_matches_newcombe_and_is_antisymmetric():
    d, lo, hi = difference_interval(56, 70, 48, 80)       # Newcombe (1998), method 10: 0.0524 to 0.3339
    assert d == pytest.approx(0.2) and lo == pytest.approx(0.0524, abs=1e-4)
    assert hi == pytest.approx(0.3339, abs=1e-4)
    d2, lo2, hi2 = difference_interval(48, 80, 56, 70)     # swap the two rates: the interval flips
    assert d2 == pytest.approx(-d) and lo2 == pytest.approx(-hi) and hi2 == pytest.approx(-lo)


def test_difference_interval_stays_in_range_and_holds_zero_for_equal_rates():
    d, lo, hi = difference_interval(5, 5, 0, 5)
    assert d == 1.0 and hi == 1.0 and 0.0 < lo < 1.0       # never past +-1
    d, lo, hi = difference_interval(8, 16, 16, 32)
    assert d == 0.0 and lo < 0.0 < hi
    narrow = difference_interval(80, 160, 160, 320)
    assert narrow[2] - narrow[1] < hi - lo                 # more scenes, a narrower interval
    with pytest.raises(ValueError, match="0 <= k <= n"):
        difference_interval(3, 2, 1, 4)


def test_paired_sign_test_counts_only_the_disagreements():
    assert paired_sign_test(0, 0) == 1.0 and paired_sign_test(3, 3) == 1.0
    assert paired_sign_test(5, 0) == pytest.approx(2 / 32)          # 2 * 0.5^5
    assert paired_sign_test(0, 5) == paired_sign_test(5, 0)
    assert paired_sign_test(8, 2) == pytest.approx(2 * (1 + 10 + 45) / 1024)
    assert paired_sign_test(10, 0) < 0.01 < paired_sign_test(3, 1)
    with pytest.raises(ValueError, match="count"):
        paired_sign_test(-1, 2)


def test_paired_mean_difference_tells_level_from_ahead():
    from ttlib.eval.rates import paired_mean_difference

    rng = np.random.default_rng(1)
    base = rng.uniform(0.6, 0.9, 64)
    ahead = paired_mean_difference(base + 0.02 + rng.normal(0, 0.005, 64), base)
    assert ahead["low"] > 0 and ahead["difference"] == pytest.approx(0.02, abs=0.003)
    assert ahead["scenes_ahead"] > 60 and ahead["scenes"] == 64 and ahead["sign_test_p"] < 1e-10
    assert ahead["scenes_ahead"] + ahead["scenes_behind"] == 64
    level = paired_mean_difference(base + rng.normal(0, 0.02, 64), base)
    assert level["low"] < 0 < level["high"]
    # many small wins and a few large losses: level on average, ahead scene by scene
    skew = paired_mean_difference(np.r_[np.full(42, 0.01), np.full(22, -0.019)], np.zeros(64))
    assert skew["low"] < 0 < skew["high"] and skew["sign_test_p"] == pytest.approx(paired_sign_test(42, 22))
    assert skew["sign_test_p"] < 0.05
    again = paired_mean_difference([0.8, 0.7, 0.9], [0.75, 0.72, 0.85])
    assert again == paired_mean_difference([0.8, 0.7, 0.9], [0.75, 0.72, 0.85])   # seeded
    assert again["low"] <= again["difference"] <= again["high"]
    for a, b in (([1.0], [1.0]), ([1, 2], [1, 2, 3]), ([1, float("nan")], [1, 2])):
        with pytest.raises(ValueError):
            paired_mean_difference(a, b)
