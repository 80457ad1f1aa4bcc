"""One scene, one noise seed, one prompt per block: the shipped V+L's plans as rows of a picture,
with the expert's demonstration as the last row (session 8).

    python tools/prompt_rows.py SEED GUIDANCE_FIRST,GUIDANCE_LAST OUT.png [all|context]

e.g. `python tools/prompt_rows.py 2000007 1,3 results/prompt_rows_2000007.png`. Each row's prompt
is "put the <block i> in front of the <block i+1>"; they are printed in row order.
"""
import sys

import numpy as np
from PIL import Image

from ttlib.bench.vdm import CHECKPOINTS, record_scenes
from ttlib.eval.grounding import grounding_prompts
from ttlib.sim.camera import Camera
from ttlib.sim.scene import Scene
from ttlib.vdm.sampling import default_model, generate

if __name__ == "__main__":
    if len(sys.argv) < 4:
        raise SystemExit(__doc__)
    seed, g = int(sys.argv[1]), tuple(float(v) for v in sys.argv[2].split(","))
    drop = sys.argv[4] if len(sys.argv) > 4 else "all"
    eps, _ = record_scenes([seed], False, progress=False)
    ep = eps[0]
    scene, cam = Scene.from_dict(ep.scene), Camera.from_dict(ep.camera)
    model, rows, n = default_model(CHECKPOINTS["VL"]), [], len(scene.blocks)
    for i, (_, prompt) in enumerate(grounding_prompts(scene, cam)):
        print(f"row {i}: {prompt}")
        plan = generate(ep.frames[0], prompt, seed=seed, model=model, guidance=g, guidance_drop=drop)
        rows.append(np.concatenate(list(plan), axis=1))
    idx = np.linspace(0, len(ep.frames) - 1, len(plan)).astype(int)
    rows.append(np.concatenate(list(ep.frames[idx]), axis=1))
    print(f"row {n}: the expert's demonstration, {ep.prompt!r}")
    h, w = rows[0].shape[:2]
    Image.fromarray(np.concatenate(rows, 0)).resize((2 * w, 2 * h * len(rows)), Image.NEAREST).save(sys.argv[3])
