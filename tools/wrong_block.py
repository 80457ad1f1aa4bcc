"""Which block did a misaligned plan move? Read `tools/plan_quality.py` outputs. (Most often
the named block's colour twin: 4 of the 6 that moved a wrong block on 64 test scenes.)

    python tools/wrong_block.py PLAN_QUALITY_OUTPUT.txt [more files]

For each scene whose verdict says "block N left its start", name block N against the task: the
reference, the named block's colour twin (the same colour, the other shape), a block of the named
block's shape, or another. Then count the plans aligned where the named block has a colour twin
and where it has none, with their SSIM minus copying's (the per-scene lines' figure in brackets;
nan where an older output lacks it).
The scenes are rebuilt from their seeds (``ttlib.sim.tasks.sample_episode_spec``, in distribution).
"""
from __future__ import annotations

import re
import sys

from ttlib.sim.tasks import colour_twin, sample_episode_spec

SCENE = re.compile(r"seed (\d+) '([^']*)'(?: \(([-+.\d]+)\))?: (.*)")   # older files: no SSIM


def role(scene, task, n: int) -> str:
    """What block n is to the task: "the reference", "the colour twin", "same shape", "another"."""
    if n == task.place_ref:
        return "the reference" + (" (also the colour twin)" if colour_twin(scene, task.pick) == n else "")
    if colour_twin(scene, task.pick) == n:
        return "the colour twin"
    return "same shape" if scene.blocks[n].shape == scene.blocks[task.pick].shape else "another"


def main(paths: list[str]) -> None:
    for path in paths:
        print(path)
        split = {True: [0, 0, 0.0], False: [0, 0, 0.0]}
        for line in open(path):
            m = SCENE.search(line)
            if not m:
                continue
            seed, prompt, verdict = int(m[1]), m[2], m[4].strip()
            d = float(m[3]) if m[3] else float("nan")
            scene, task = sample_episode_spec(seed, ood=False)
            twin = colour_twin(scene, task.pick) is not None
            row = split[twin]
            row[0] += verdict == "aligned"
            row[1] += 1
            row[2] += d
            for n in sorted({int(k) for k in re.findall(r"block (\d) left its start", verdict)}):
                print(f"  seed {seed} {prompt!r}: moved the {scene.blocks[n].name}, {role(scene, task, n)}")
        for twin, (k, n, total) in split.items():
            if n:
                print(f"  {'colour twin' if twin else 'no twin':11s} aligned {k} / {n}, "
                      f"SSIM minus copying's mean {total / n:+.4f}")


if __name__ == "__main__":
    main(sys.argv[1:])
