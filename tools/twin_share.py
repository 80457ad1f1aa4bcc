"""What share of a video leg's draws goes to clips whose named block has a colour twin?

    python tools/twin_share.py --data train,train_second,...  [--twin-oversample F]

``ClipDataset.twin_pick_weights`` gives such a clip weight F and the others 1, so the share is
T F / (T F + N - T) over the leg's N clips, T of them with a twin (read from each episode's scene
and task; the faint-block weights, which multiply these, are left out). The colour-twin phase's second leg
was chosen with it: the first leg's folders at F = 2 draw 0.58 twin clips, the second's at F = 1
draw 0.58 too.
"""
import argparse
import json
import zipfile
from pathlib import Path
from types import SimpleNamespace

from ttlib import config
from ttlib.data.episodes import read_manifest
from ttlib.eval.alignment import names_a_colour_twin


def twin_counts(folder: Path) -> tuple[int, int]:
    """(clips, clips whose named block has a colour twin) in one recorded folder."""
    manifest = read_manifest(folder)
    if manifest is None:
        raise SystemExit(f"{folder} has no manifest: record it first")
    n = twin = 0
    for e in manifest["episodes"]:
        with zipfile.ZipFile(folder / e["file"]) as zf:   # the metadata alone, not the frames
            meta = json.loads(zf.read("meta.json"))
        n += 1
        twin += names_a_colour_twin(SimpleNamespace(**meta))
    return n, twin


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="folders under runs/data, comma-separated")
    ap.add_argument("--twin-oversample", type=float, default=1.0, help="the leg's factor F (1: none)")
    args = ap.parse_args(argv)
    if args.twin_oversample <= 0:
        ap.error("--twin-oversample must be > 0")
    total = twins = 0
    for name in args.data.split(","):
        n, t = twin_counts(config.RUNS / "data" / name)
        print(f"{name:<24} {n:>5} clips, {t:>5} with a colour twin")
        total, twins = total + n, twins + t
    f = args.twin_oversample
    share = twins * f / (twins * f + total - twins)
    print(f"{total} clips, {twins} with a twin; drawn at F = {f:g}: {share:.3f} of the draws")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
