"""Does the V+L model move the block the prompt names? Same scene, same seed, one prompt per block.

    python tools/prompt_grounding.py [--episodes 8] [--seeds A:B] [--vl CHECKPOINT]

For each in-distribution validation scene and each block i in
it, the shipped V+L model makes a plan for "put the <block i> in front of the <block i+1>" from
the same first frame and the same noise seed,
so only the prompt changes. In each plan the judge's colour masks say how much of every block is
still at its start in the last frame (``Judgement.pick_left`` for the named block,
``others_kept`` for the rest). Printed: how often the block that lost the most is the named one
(chance: 1 / blocks in the scene), and the mean share kept by the named block and by the others.
A model that ignores its prompt moves the same block whatever the prompt says.
"""
from __future__ import annotations

import argparse

import numpy as np


def main() -> None:
    from ttlib import config
    from ttlib.bench.vdm import CHECKPOINTS, record_scenes
    from ttlib.eval.grounding import grounding_prompts, grounding_summary, kept_shares
    from ttlib.sim.camera import Camera
    from ttlib.sim.scene import Scene
    from ttlib.vdm.sampling import default_model, generate

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--seeds", default="", help="A:B (default: the first N in-distribution validation seeds)")
    ap.add_argument("--vl", default="", help="a V+L checkpoint (default: the shipped one)")
    ap.add_argument("--guidance", default="1,3", help="guidance scale at the first and last frame")
    ap.add_argument("--guidance-drop", default=None, choices=("all", "context"),
                    help="what the unconditional branch lacks (ttlib.vdm.generate)")
    args = ap.parse_args()
    guidance = tuple(float(v) for v in args.guidance.split(","))
    seeds = (list(range(*map(int, args.seeds.split(":")))) if args.seeds
             else list(range(*config.seed_range("val")))[:args.episodes])
    eps, failed = record_scenes(seeds, False, progress=False)
    if args.vl:
        from ttlib.vdm.training import load_video_model
        model = load_video_model(args.vl, expect={"mode": "VL"}).eval()
    else:
        model = default_model(CHECKPOINTS["VL"])
    hits, contrast, kept_named, kept_other = [], [], [], []
    for ep in eps:
        scene, camera = Scene.from_dict(ep.scene), Camera.from_dict(ep.camera)
        rows = []
        for task, prompt in grounding_prompts(scene, camera):
            plan = generate(ep.frames[0], prompt, seed=int(ep.seed), model=model, guidance=guidance,
                            guidance_drop=args.guidance_drop)
            kept = kept_shares(plan, scene, task, camera)
            rows.append(kept)
            i, least = task.pick, int(kept.argmin())
            kept_named.append(kept[i])
            kept_other.extend(np.delete(kept, i))
            print(f"seed {ep.seed} {prompt!r}: lost most = block {least} "
                  f"({'named' if least == i else 'not named'}); kept "
                  + ", ".join(f"{b}:{v:.2f}" for b, v in enumerate(kept)), flush=True)
        s = grounding_summary(np.stack(rows))
        hits.append(s["hit_rate"])
        contrast.append(s["contrast"])
        print(f"  seed {ep.seed}: the block that lost most, per prompt: {s['moved_most']}", flush=True)
    print(f"\nmodel {args.vl or 'shipped V+L'}; guidance {guidance}, unconditional branch without: {args.guidance_drop or 'the profile default'}")
    print(f"{len(kept_named)} plans on {len(eps)} scenes: the block that lost most is the named one in "
          f"{np.mean(hits):.2f} of them (chance 0.25); mean share still at its start: "
          f"named block {np.mean(kept_named):.2f}, other blocks {np.mean(kept_other):.2f}; a block's "
          f"share when named minus when not (ttlib.eval.grounding): {np.mean(contrast):+.3f}")


if __name__ == "__main__":
    main()
