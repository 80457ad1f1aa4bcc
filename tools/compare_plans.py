"""Compare two models' plans scene by scene, from two outputs of tools/plan_quality.py on the same
scenes: how many scenes both, only one or neither align, and the paired sign test.

    python tools/compare_plans.py OLD.txt NEW.txt     # each the output of tools/plan_quality.py

Two models measured on the same scenes are paired: a scene that both align (or neither) says
nothing about which is better, only the scenes where they disagree do (`ttlib.eval.rates.
paired_sign_test`, McNemar's exact test). Each file's first "each scene" section is read.
"""
import argparse
import re
import sys
from pathlib import Path

from ttlib.eval.rates import paired_sign_test, rate_with_interval

SCENE = re.compile(r"^  seed (\d+) '.*'(?: \([-+.\d]+\))?: (.*)$")   # newer outputs add (SSIM - copy)


def verdicts(path: Path) -> dict[int, bool]:
    """{seed: aligned} from the first "each scene" section of a plan_quality output."""
    found, inside = {}, False
    for line in path.read_text().splitlines():
        if line.endswith(": each scene") or line.endswith(": each scene (SSIM minus copying's)"):
            if inside:
                break
            inside = True
            continue
        m = SCENE.match(line) if inside else None
        if m:
            found[int(m.group(1))] = m.group(2) == "aligned"
        elif inside and found and not line.strip():
            break
    if not found:
        raise ValueError(f"{path}: no 'each scene' section with seed lines (is it a plan_quality output?)")
    return found


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("first", type=Path)
    ap.add_argument("second", type=Path)
    args = ap.parse_args(argv)
    try:
        a, b = verdicts(args.first), verdicts(args.second)
    except (OSError, ValueError) as err:
        print(f"compare_plans: {err}", file=sys.stderr)
        return 2
    if set(a) != set(b):
        print(f"the two files hold different scenes ({len(set(a) ^ set(b))} differ): not paired",
              file=sys.stderr)
        return 2
    both = sum(a[s] and b[s] for s in a)
    only_a = sum(a[s] and not b[s] for s in a)
    only_b = sum(b[s] and not a[s] for s in a)
    n = len(a)
    print(f"{args.first}: aligned {rate_with_interval(sum(a.values()), n)}")
    print(f"{args.second}: aligned {rate_with_interval(sum(b.values()), n)}")
    neither = n - both - only_a - only_b
    print(f"both {both}, only the first {only_a}, only the second {only_b}, neither {neither}")
    print(f"paired sign test (two-sided): p = {paired_sign_test(only_a, only_b):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
