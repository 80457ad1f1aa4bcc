"""Does DiVA do better when it is asked more often than once per chunk? (session 11)

    python tools/requery_check.py CKPT --every E [--ensemble M] [--seeds 1000030:1000080] [--ood] [--out FILE]

The paper executes the whole chunk of k = 10 actions before it queries again (appendix, "Rollout").
Here the policy is queried every E steps (E divides k) and the first E actions are executed, or,
with --ensemble M, queried every step and each step's action is ACT's temporal ensemble: the
weighted mean of the predictions for that step from the last k chunks, weight exp(-M i) with i = 0
the oldest (ACT's default M = 0.01). The robot-state input keeps its training meaning, the move over
the last k steps (chunk_motion), from the poses seen at each query. Validation seeds only; the
same failure modes as tools/failure_modes.py.
"""
from __future__ import annotations

import argparse
import collections
import time

import numpy as np
import torch


def requery_runner(base, every: int, ensemble: float | None):
    """Wrap a DiVARunner: query every ``every`` steps (or every step with an ensemble)."""
    from ttlib.policy.inputs import robot_state

    k = base.config.chunk
    if k % every:
        raise SystemExit(f"--every must divide the chunk ({k}), got {every}")
    step = 1 if ensemble is not None else every

    class Requery:
        name, demo, needs_frames = base.name, base.demo, True

        def reset(self, scene, task, first_frame, info):
            base.reset(scene, task, first_frame, info)
            self.xyz, self.chunks = [], collections.deque(maxlen=k)

        def act(self, obs):
            ee = np.asarray(obs["ee_pose"], np.float32)
            self.xyz.append(torch.as_tensor(ee[:3]))
            back = max(len(self.xyz) - 1 - k // step, 0)          # the pose k steps ago
            motion = self.xyz[-1] - self.xyz[back]
            frame = torch.from_numpy(np.ascontiguousarray(obs["frame"])).permute(2, 0, 1)[None]
            pose = robot_state(ee, obs.get("finger_width"), base.config.gripper_state, motion)[None]
            chunk = base.model.predict_chunk(frame, pose, **base.extra_inputs)[0].float().numpy()
            if ensemble is None:
                return chunk[:every]
            self.chunks.append(chunk)
            n = len(self.chunks)                 # chunk j (oldest first) was issued n-1-j steps ago
            preds = np.stack([c[n - 1 - j] for j, c in enumerate(self.chunks)])
            w = np.exp(-ensemble * np.arange(n))
            return ((w[:, None] * preds).sum(0) / w.sum())[None]

    if not getattr(base.config, "velocity_state", False):
        raise SystemExit("this check is for the velocity-state DiVA")
    return Requery()


def main() -> None:
    from ttlib import config
    from ttlib.eval.failures import failure_mode
    from ttlib.eval.rollout import make_runner, make_world, rollout_episode

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint")
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--ensemble", type=float, default=None)
    ap.add_argument("--seeds", default="1000030:1000080")
    ap.add_argument("--ood", action="store_true")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    try:
        seeds = config.parse_seeds(args.seeds, within="val")
    except ValueError as e:
        raise SystemExit(str(e)) from None
    torch.set_num_threads(1)
    world = make_world()
    runner = requery_runner(make_runner("diva-oracle", args.checkpoint), args.every, args.ensemble)
    counts, t0 = collections.Counter(), time.perf_counter()
    with torch.no_grad():
        for s in seeds:
            counts[failure_mode(rollout_episode(runner, s, ood=args.ood, world=world))] += 1
    how = f"ensemble m={args.ensemble:g}" if args.ensemble is not None else f"every {args.every}"
    text = (f"{args.checkpoint} queried {how} on {'OOD ' if args.ood else ''}validation seeds "
            f"{args.seeds} ({time.perf_counter() - t0:.0f} s): "
            + ", ".join(f"{k} {v}" for k, v in counts.most_common()))
    print(text)
    if args.out:
        with open(args.out, "a") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
