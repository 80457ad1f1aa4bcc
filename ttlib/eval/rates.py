"""How sure a rate measured on a few scenes is: the Wilson score interval of k successes in n trials.

Session 19: the shipped video model aligned on 9 of the 16 test scenes its legs had been chosen on
(0.56), on 12 of 32 validation scenes (0.38) and on 2 of 16 other unseen scenes (0.12). On 16 scenes
one scene is 0.06, and the 95 % interval of 9 / 16 runs from 0.33 to 0.77: two models 0.06 apart on
16 scenes cannot be told apart, and a rate picked as the best of several looks better than it is.

    p = k / n,   centre = (p + z^2 / 2n) / (1 + z^2 / n),
    half width = z / (1 + z^2 / n) * sqrt(p (1 - p) / n + z^2 / 4n^2)

Wilson's interval rather than p +- z sqrt(p (1 - p) / n): it stays inside [0, 1] and is not empty at
k = 0 or k = n, which on a handful of scenes is where rates often are.
"""
from __future__ import annotations

import math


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
