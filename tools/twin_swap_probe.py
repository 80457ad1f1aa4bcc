"""Does the shape word choose the block? Two prompts per colour-twin scene, the same noise.

    python tools/twin_swap_probe.py [--seeds 1000986:1001111] [--vl CHECKPOINT] [--episodes N]

In a scene whose named block has a colour twin (the same colour, the other shape,
``ttlib.sim.tasks.colour_twin``), the model makes two plans from the same first frame and the same
noise seed: one for the scene's own task ("put the green cube behind the red cylinder") and one for
the same task with the twin as the pick ("put the green cylinder behind the red cylinder"; where
the twin is the reference, the two swap roles, as in ``twin_task_spec``). The two prompts differ
in the shape word alone. For each plan the judge's colour masks give every block's share still at
its start in the last frame (``ttlib.eval.grounding.kept_shares``); the plan *chose* the named
block when the named block kept less of itself than its twin did.

Printed per scene, then: how often each prompt's plan chose its own named block, and in how many
scenes both did, so that the shape word switched the moving block. A model that reads colour and
ignores shape moves the same block for both prompts: one of the two right at the most.
Measured on the default 32 twin-only validation scenes: the shape word switched the block in 3
before the colour-twin legs, in 17 after the first, in 21 after the second (notes/LOG.md).
"""
from __future__ import annotations

import argparse


def swapped_task(task, twin: int):
    """The task with the twin as its pick; where the twin is the reference, the two swap roles."""
    from ttlib.sim.tasks import Task

    ref = task.pick if twin == task.place_ref else task.place_ref
    return Task(task.relation, twin, ref)


def twin_seeds(seeds) -> list[int]:
    """The seeds whose own task names a block with a colour twin, from the task alone (no
    simulation), so that only those scenes are recorded."""
    from ttlib import config
    from ttlib.sim.camera import Camera
    from ttlib.sim.tasks import colour_twin, sample_episode_spec

    camera = Camera(tuple(config.profile().sim.image_hw))
    out = []
    for seed in seeds:
        scene, task = sample_episode_spec(seed, ood=False, camera=camera)
        if colour_twin(scene, task.pick) is not None:
            out.append(int(seed))
    return out


def main() -> None:
    import numpy as np

    from ttlib.bench.vdm import CHECKPOINTS, record_scenes
    from ttlib.eval.grounding import kept_shares
    from ttlib.sim.camera import Camera
    from ttlib.sim.scene import Scene
    from ttlib.sim.tasks import Task, colour_twin, regular_prompt
    from ttlib.vdm.sampling import default_model, generate

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="1000986:1001111",
                    help="A:B, the scenes to look in; only those whose named block has a colour twin count "
                         "(default: the 32 twin-only validation scenes the first colour-twin leg was shipped on)")
    ap.add_argument("--episodes", type=int, default=32, help="at most this many twin scenes")
    ap.add_argument("--vl", default="", help="a V+L checkpoint (default: the shipped one)")
    args = ap.parse_args()
    a, b = (int(v) for v in args.seeds.split(":"))
    eps, _ = record_scenes(twin_seeds(range(a, b)), False, progress=False)
    twins = [(ep, colour_twin(Scene.from_dict(ep.scene), Task.from_dict(ep.task).pick)) for ep in eps]
    twins = [(ep, t) for ep, t in twins if t is not None][:args.episodes]   # the expert may fail some
    if not twins:
        raise SystemExit(f"no scene in {args.seeds} names a block with a colour twin")
    if args.vl:
        from ttlib.vdm.training import load_video_model

        model = load_video_model(args.vl, expect={"mode": "VL"}).eval()
    else:
        model = default_model(CHECKPOINTS["VL"])
    own_right, twin_right, both = [], [], []
    for ep, twin in twins:
        scene, camera, own = Scene.from_dict(ep.scene), Camera.from_dict(ep.camera), Task.from_dict(ep.task)
        chose = []
        for task, other in ((own, twin), (swapped_task(own, twin), own.pick)):
            prompt = regular_prompt(scene, task, camera)
            plan = generate(ep.frames[0], prompt, seed=int(ep.seed), model=model)
            kept = kept_shares(plan, scene, task, camera)
            chose.append(bool(kept[task.pick] < kept[other]))
            print(f"seed {ep.seed} {prompt!r}: named block kept "
                  f"{kept[task.pick]:.2f}, its twin {kept[other]:.2f} -> "
                  f"{'chose the named block' if chose[-1] else 'did not'}", flush=True)
        own_right.append(chose[0])
        twin_right.append(chose[1])
        both.append(chose[0] and chose[1])
    n = len(twins)
    print(f"\nmodel {args.vl or 'shipped V+L'}; {n} colour-twin scenes from {args.seeds}, 2 plans each")
    print(f"the scene's own prompt chose its named block in {sum(own_right)} / {n}; the twin's prompt "
          f"in {sum(twin_right)} / {n}; both (the shape word switched the block) in {sum(both)} / {n} "
          f"({np.mean(both):.2f})")


if __name__ == "__main__":
    main()
