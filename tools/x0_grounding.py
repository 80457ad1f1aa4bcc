"""When does a V+L plan decide which block moves? The denoiser's own guess of the clean video
(its x0 prediction) along the sampler's path, judged like a finished plan.

    python tools/x0_grounding.py [--episodes 8] [--vl CHECKPOINT] [--steps-shown 0,6,12,18,24]

The same scenes, prompts and seeds as tools/prompt_grounding.py (one prompt per block, the same
noise, so only the prompt changes). While ``ttlib.vdm.generate`` samples, every conditional
denoiser output is kept; at the Heun steps listed, the first evaluation's x0 prediction is decoded
and the judge's colour masks say which block has left its start the most. Printed per step: how
often that block is the named one (chance 0.25). If the early guesses follow the prompt and the
late ones do not, the sampler's path loses the prompt; if no guess follows it, the denoiser never
decides by the prompt.
"""
from __future__ import annotations

import argparse

import numpy as np
import torch


def main() -> None:
    from ttlib import config
    from ttlib.bench.vdm import CHECKPOINTS, record_scenes
    from ttlib.eval.grounding import grounding_prompts, grounding_summary, kept_shares
    from ttlib.sim.camera import Camera
    from ttlib.sim.scene import Scene
    from ttlib.vdm.frames import to_uint8
    from ttlib.vdm.sampling import default_autoencoder, default_model, generate

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--vl", default="", help="a V+L checkpoint (default: the shipped one)")
    ap.add_argument("--steps-shown", default="0,4,8,12,16,20,24")
    args = ap.parse_args()
    shown = [int(s) for s in args.steps_shown.split(",")]
    seeds = list(range(*config.seed_range("test")))[:args.episodes]
    eps, _ = record_scenes(seeds, False, progress=False)
    if args.vl:
        from ttlib.vdm.training import load_video_model
        model = load_video_model(args.vl, expect={"mode": "VL"}).eval()
    else:
        model = default_model(CHECKPOINTS["VL"])
    ae = default_autoencoder()
    calls = []
    plain = model.denoise

    def recording(x, sigma, *rest):      # keep the conditional branch's x0 guess of every call
        d = plain(x, sigma, *rest)
        calls.append((float(torch.as_tensor(sigma).flatten()[0]), d[:1].detach().clone()))
        return d

    model.denoise = recording
    keys = shown + ["final"]
    hits, contrast = {k: [] for k in keys}, {k: [] for k in keys}
    for ep in eps:
        scene, camera = Scene.from_dict(ep.scene), Camera.from_dict(ep.camera)
        kept = {k: [] for k in keys}            # per step: rows of the kept matrix
        for task, prompt in grounding_prompts(scene, camera):
            calls.clear()
            with torch.no_grad():
                plan = generate(ep.frames[0], prompt, seed=int(ep.seed), model=model, autoencoder=ae)
            line = []
            for k in keys:
                if k == "final":
                    sigma, frames = 0.0, plan
                else:  # Heun: two evaluations per step except the last; step k's first is call 2k
                    sigma, x0 = calls[2 * k]
                    with torch.no_grad():
                        frames = to_uint8(ae.decode(x0[0])).permute(0, 2, 3, 1).cpu().numpy()
                    frames[0] = ep.frames[0]
                row = kept_shares(frames, scene, task, camera)
                kept[k].append(row)
                line.append(f"{k}@{sigma:.2g}:{int(row.argmin())}")
            print(f"seed {ep.seed} prompt names block {task.pick}: block that left most per step "
                  + " ".join(line), flush=True)
        for k in keys:
            s = grounding_summary(np.stack(kept[k]))
            hits[k].append(s["hit_rate"])
            contrast[k].append(s["contrast"])
    print(f"\nmodel {args.vl or 'shipped V+L'}; {4 * len(eps)} plans; the named block left most "
          "(chance 0.25), by Heun step of the x0 guess:")
    print("  and the share of a block still at its start when the prompt names it, minus when it names "
          "another block (below 0: naming a block makes it move)")
    for k in keys:
        print(f"  step {k!s:>5}: named block left most {np.mean(hits[k]):.2f}; kept when named minus "
              f"when not {np.mean(contrast[k]):+.3f}")


if __name__ == "__main__":
    main()
