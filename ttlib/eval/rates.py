"""How sure a rate measured on a few scenes is: the Wilson score interval of k successes in n trials.

Why: a video model aligned on 9 of the 16 test scenes its legs had been chosen on
(0.56), on 12 of 32 validation scenes (0.38) and on 2 of 16 other unseen scenes (0.12). On 16 scenes
one scene is 0.06, and the 95 % interval of 9 / 16 runs from 0.33 to 0.77: two models 0.06 apart on
16 scenes cannot be told apart, and a rate picked as the best of several looks better than it is.

    p = k / n,   centre = (p + z^2 / 2n) / (1 + z^2 / n),
    half width = z / (1 + z^2 / n) * sqrt(p (1 - p) / n + z^2 / 4n^2)

Wilson's interval rather than p +- z sqrt(p (1 - p) / n): it stays inside [0, 1] and is not empty at
k = 0 or k = n, which on a handful of scenes is where rates often are.

The two comparisons a choice needs: ``difference_interval`` for two rates on two
sets of scenes (a model's training scenes against validation scenes), ``paired_sign_test`` for two
models on the same scenes (only the scenes where they disagree count).

And ``paired_mean_difference`` for a score, not a rate: SSIM or PSNR of two kinds of
plan on the same scenes, per scene. Its interval is a bootstrap over the scenes' differences, so a
"level" on 16 scenes can be told from a "behind".
"""
from __future__ import annotations

import math

import numpy as np


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """(low, high) of the Wilson score interval of k successes in n trials (z = 1.96: 95 %)."""
    if isinstance(k, bool) or isinstance(n, bool) or int(k) != k or int(n) != n:
        raise ValueError(f"k and n must be whole counts, got k={k!r}, n={n!r}")
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n and n >= 1, got k={k}, n={n}")
    if z <= 0:
        raise ValueError(f"z must be > 0, got {z}")
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def rate_with_interval(k: int, n: int, z: float = 1.96) -> str:
    """'0.38 [0.23, 0.55] (12 / 32)': the rate, its interval and the counts, for tables."""
    lo, hi = wilson_interval(k, n, z)
    return f"{k / n:.2f} [{lo:.2f}, {hi:.2f}] ({k} / {n})"


def difference_interval(k1: int, n1: int, k2: int, n2: int, z: float = 1.96) -> tuple[float, float, float]:
    """(difference, low, high): p1 - p2 of two independent rates and its interval from their two
    Wilson intervals (Newcombe 1998, method 10).

        d = p1 - p2,   low = d - sqrt((p1 - l1)^2 + (u2 - p2)^2),   high = d + sqrt((u1 - p1)^2 + (p2 - l2)^2)

    Independent: two sets of scenes, e.g. a model's own training scenes against validation scenes.
    Two models on the *same* scenes are paired, and this interval is then too wide (conservative).
    """
    l1, u1 = wilson_interval(k1, n1, z)
    l2, u2 = wilson_interval(k2, n2, z)
    p1, p2 = k1 / n1, k2 / n2
    d = p1 - p2
    return d, d - math.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2), d + math.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2)


def paired_sign_test(wins: int, losses: int) -> float:
    """Two-sided exact p-value that two models on the *same* scenes align equally often, from the
    scenes where they disagree: ``wins`` that only the first aligns, ``losses`` only the second
    (McNemar's exact test). The scenes both or neither align say nothing about which
    is better. With no disagreement the answer is 1.0."""
    for name, v in (("wins", wins), ("losses", losses)):
        if isinstance(v, bool) or int(v) != v or v < 0:
            raise ValueError(f"{name} must be a count >= 0, got {v!r}")
    n, k = int(wins + losses), int(min(wins, losses))
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def paired_mean_difference(a, b, level: float = 0.95, resamples: int = 10_000, seed: int = 0) -> dict:
    """The mean of a - b over paired scores (one per scene, e.g. V+L's SSIM and copying's on the
    same scenes) and its percentile bootstrap interval: resample the scenes' differences with
    replacement ``resamples`` times (seeded, so the same scores give the same interval).

        d_i = a_i - b_i,   mean = (1/n) sum_i d_i,   interval: the (1 - level)/2 and (1 + level)/2
        quantiles of the mean of n draws from {d_i}

    Returns {"difference", "low", "high", "scenes_ahead", "scenes_behind", "scenes", "sign_test_p"}:
    ``scenes_ahead`` counts d_i > 0, ``scenes_behind`` d_i < 0, and ``sign_test_p`` is
    :func:`paired_sign_test` on those two counts, which asks a different question: is a scene more
    often won than lost, however large the wins? (On 64 test scenes V+L's SSIM was
    above copying's on 42 and below on 22, p = 0.017, while the mean was +0.001 [-0.008, +0.010].)
    An interval that holds 0 says the means cannot be told apart on these scenes.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.ndim != 1 or a.shape != b.shape or len(a) < 2:
        raise ValueError(f"give two 1-d sequences of the same length >= 2 (one score a scene), got "
                         f"shapes {a.shape} and {b.shape}")
    if not 0 < level < 1:
        raise ValueError(f"level must lie in (0, 1), got {level}")
    if not np.isfinite(a).all() or not np.isfinite(b).all():
        raise ValueError("scores must be finite")
    d = a - b
    draws = np.random.default_rng(seed).integers(0, len(d), size=(int(resamples), len(d)))
    means = d[draws].mean(1)
    low, high = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    ahead, behind = int((d > 0).sum()), int((d < 0).sum())
    return {"difference": float(d.mean()), "low": float(low), "high": float(high),
            "scenes_ahead": ahead, "scenes_behind": behind, "scenes": len(d),
            "sign_test_p": paired_sign_test(ahead, behind)}
