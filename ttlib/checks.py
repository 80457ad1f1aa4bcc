"""Exercise checks for the notebooks.

Each exercise in a notebook is followed by a cell that calls one of these. Three outcomes:

- the learner has not written it yet (the stub raises NotImplementedError): say "not done yet" and
  let the notebook go on, since everything after an exercise uses the ttlib reference;
- the answer is wrong: raise AssertionError with a readable difference (input, expected, got);
- the answer is right: print a tick.
"""
from __future__ import annotations

from typing import Any, Callable, Iterable

import numpy as np

__all__ = ["check", "check_value", "NotDoneYet"]


class NotDoneYet(Exception):
    """Raised internally when a learner's function is still the stub."""


def _to_numpy(x: Any):
    try:
        import torch

        if isinstance(x, torch.Tensor):
            return x.detach().cpu().float().numpy() if x.is_floating_point() else x.detach().cpu().numpy()
    except ImportError:
        pass
    if isinstance(x, (list, tuple)) and x and all(isinstance(v, (int, float, np.number)) for v in x):
        return np.asarray(x)
    return x


def _short(x: Any, limit: int = 200) -> str:
    arr = _to_numpy(x)
    if isinstance(arr, np.ndarray):
        with np.printoptions(precision=5, threshold=12, edgeitems=3, suppress=True):
            text = f"array(shape={arr.shape}, dtype={arr.dtype}) {arr}"
    else:
        text = repr(arr)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _difference(got: Any, expected: Any, atol: float, rtol: float, path: str = "") -> str | None:
    """None when ``got`` matches ``expected``; otherwise a sentence saying where and how it differs."""
    where = f" at {path}" if path else ""
    if isinstance(expected, dict):
        if not isinstance(got, dict) or set(got) != set(expected):
            return f"expected a dict with keys {sorted(expected)}{where}, got {_short(got)}"
        for k in expected:
            d = _difference(got[k], expected[k], atol, rtol, f"{path}[{k!r}]")
            if d:
                return d
        return None
    if isinstance(expected, (tuple, list)) and not (
        expected and all(isinstance(v, (int, float, np.number)) for v in expected)
    ):
        if not isinstance(got, (tuple, list)) or len(got) != len(expected):
            return f"expected a sequence of {len(expected)} items{where}, got {_short(got)}"
        for i, (g, e) in enumerate(zip(got, expected)):
            d = _difference(g, e, atol, rtol, f"{path}[{i}]")
            if d:
                return d
        return None
    g, e = _to_numpy(got), _to_numpy(expected)
    if isinstance(e, (np.ndarray, int, float, np.number)) and not isinstance(e, bool):
        if g is None:
            return f"got None{where}: did the function forget to return its result?"
        try:
            g_arr, e_arr = np.asarray(g, dtype=float), np.asarray(e, dtype=float)
        except (TypeError, ValueError):
            return f"expected a number or array{where}, got {_short(got)}"
        if g_arr.shape != e_arr.shape:
            return f"shape differs{where}: expected {e_arr.shape}, got {g_arr.shape}"
        if not np.all(np.isfinite(g_arr) == np.isfinite(e_arr)):
            return f"non-finite values differ{where}: expected {_short(e)}, got {_short(g)}"
        bad = ~np.isclose(g_arr, e_arr, atol=atol, rtol=rtol, equal_nan=True)
        if bad.any():
            idx = tuple(int(i) for i in np.argwhere(bad)[0]) if g_arr.ndim else ()
            worst = float(np.nanmax(np.abs(g_arr - e_arr)))
            first = f" first at index {idx}: expected {e_arr[idx]:.6g}, got {g_arr[idx]:.6g};" if idx else ""
            return (f"values differ{where}:{first} {int(bad.sum())} of {bad.size} entries off, "
                    f"largest difference {worst:.3g} (tolerance atol={atol}, rtol={rtol})")
        return None
    if got != expected:
        return f"expected {_short(expected)}{where}, got {_short(got)}"
    return None


def _call(fn: Callable, args: tuple):
    try:
        return fn(*args)
    except NotImplementedError as err:
        raise NotDoneYet(str(err)) from None


def check(learner_fn: Callable, reference_fn: Callable, cases: Iterable, name: str | None = None,
          atol: float = 1e-5, rtol: float = 1e-4) -> bool:
    """Compare a learner's function with the reference on each case (a tuple of arguments).

    Returns True when every case matches, False when the function is still a stub; raises
    AssertionError with the first difference otherwise.
    """
    name = name or getattr(learner_fn, "__name__", "your function")
    cases = [c if isinstance(c, tuple) else (c,) for c in cases]
    if not cases:
        raise ValueError("check() needs at least one case")
    for i, args in enumerate(cases):
        try:
            got = _call(learner_fn, args)
        except NotDoneYet:
            print(f"… {name}: not done yet (the stub raises NotImplementedError). "
                  "The rest of the notebook uses the reference, so you can go on.")
            return False
        expected = reference_fn(*args)
        diff = _difference(got, expected, atol, rtol)
        if diff:
            shown = ", ".join(_short(a, 80) for a in args)
            raise AssertionError(f"✗ {name}, case {i + 1} of {len(cases)} (arguments: {shown}): {diff}")
    print(f"✓ {name}: all {len(cases)} cases match the reference")
    return True


def check_value(value: Any, expected: Any, name: str = "your answer", atol: float = 1e-5,
                rtol: float = 1e-4) -> bool:
    """Check a value (or a zero-argument callable that computes it) against the expected one."""
    if callable(value):
        try:
            value = _call(value, ())
        except NotDoneYet:
            print(f"… {name}: not done yet (the stub raises NotImplementedError). "
                  "The rest of the notebook uses the reference, so you can go on.")
            return False
    diff = _difference(value, expected, atol, rtol)
    if diff:
        raise AssertionError(f"✗ {name}: {diff}")
    print(f"✓ {name}: matches")
    return True
