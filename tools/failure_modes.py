"""Why a DiVA rollout fails: each failed validation episode sorted into one failure mode.

    python tools/failure_modes.py CKPT [--seeds 1000030:1000080] [--ood] [--clamp K] [--out results/failure_modes.txt]

Runs the oracle-plan rollout (the benchmark's rules) on validation seeds, one thread, and names the
failure of each failed episode with ttlib.eval.failures (wrong block, no reach, no grasp,
misplaced), with its task and how far the block ended from the goal. `bench rollouts` reports the
same counts on the test scenes. --ood: the same validation seeds as OOD scenes (four identical
blocks), so OOD fixes can be chosen without the test seeds. --clamp K: every normalised pose input
clamped to [-K, K] on top of the pose normaliser's hold (K = 4: 45 + 39 of 100 placed
against 45 + 38 with the hold alone, so nothing of it is in ttlib). --binary-gripper: each gripper
command snapped to +-1 (87 + 89 of 100 placed against 91 + 91 continuous, so the
rollout keeps the policy's own command). --oracle-turn: a diagnostic that reads the picked block's
true yaw: each executed step's turn is replaced by the turn to its grasp yaw (75 / 74
with the phase-5 DiVA, 98 / 97 with the start-frame fine-tune). Each summary also counts success by
the picked block's shape (every phase-5 failure picked a cube).
"""
from __future__ import annotations

import argparse
import collections
import time

import numpy as np
import torch


def main() -> None:
    from ttlib import config
    from ttlib.eval.failures import failure_mode
    from ttlib.eval.rollout import make_runner, make_world, rollout_episode
    from ttlib.sim.tasks import goal_position, sample_episode_spec

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoint")
    ap.add_argument("--seeds", default="1000030:1000080")
    ap.add_argument("--ood", action="store_true", help="OOD scenes on the validation seeds")
    ap.add_argument("--clamp", type=float, default=None, help="clamp the normalised pose inputs to +-K")
    ap.add_argument("--binary-gripper", action="store_true",
                    help="each gripper command snapped to +-1 (the expert's only two values)")
    ap.add_argument("--oracle-turn", action="store_true",
                    help="each executed step's turn replaced by the turn to the picked cube's grasp yaw")
    ap.add_argument("--yaw-control", default=None, choices=("chunk", "head"),
                    help="how the hand turns (PolicyConfig.yaw_control; default: the checkpoint's)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    try:
        seeds = config.parse_seeds(args.seeds, within="val")
    except ValueError as e:
        raise SystemExit(str(e)) from None
    torch.set_num_threads(1)
    world, runner = make_world(), make_runner("diva-oracle", args.checkpoint)
    if args.yaw_control:
        runner.yaw_control = args.yaw_control
    if args.clamp is not None:
        plain, k = runner.model.pose_norm.normalize, args.clamp
        runner.model.pose_norm.normalize = lambda x: plain(x).clamp(-k, k)
    if args.binary_gripper:
        plain_act = runner.act

        def snapped(obs):
            a = plain_act(obs).copy()
            a[:, 6] = np.where(a[:, 6] >= 0, 1.0, -1.0)
            return a
        runner.act = snapped
    if args.oracle_turn:
        from ttlib.eval.rollout import turn_towards
        from ttlib.sim.expert import grasp_yaw

        plain_step, plain_reset, aim = world.step, world.reset, {}

        def reset(scene, *a, **k):       # also the oracle plan's own demonstration: not turned here
            aim.update(yaw=None, active=False)
            return plain_reset(scene, *a, **k)

        plain_runner_reset = runner.reset

        def runner_reset(*a, **k):       # the policy's episode begins: turn from now on
            aim["active"] = True
            return plain_runner_reset(*a, **k)

        def step(action):
            if not aim["active"]:
                return plain_step(action)
            if aim["yaw"] is None:
                block = world.block_poses()[aim["pick"]]
                aim["yaw"] = grasp_yaw(block[3:7], aim["shape"], 0.0)
            a = np.array(action, np.float32)
            a[5] = turn_towards(aim["yaw"], world.ee_pose())
            return plain_step(a)
        world.reset, world.step, runner.reset = reset, step, runner_reset
    counts, by_kind, lines, t0 = collections.Counter(), collections.Counter(), [], time.perf_counter()
    for s in seeds:
        scene, task = sample_episode_spec(s, args.ood, world.camera)
        goal = goal_position(scene, task, world.camera)
        if args.oracle_turn:
            aim.update(pick=task.pick, shape=scene.blocks[task.pick].shape)
        r = rollout_episode(runner, s, ood=args.ood, world=world)
        mode = failure_mode(r)
        final = float(np.linalg.norm(r["trajectory"][-1, :2] - np.asarray(goal)[:2]))
        counts[mode] += 1
        by_kind[(task.kind, mode == "success")] += 1
        by_kind[(scene.blocks[task.pick].shape, mode == "success")] += 1
        if mode != "success":
            lines.append(f"seed {s} ({task.kind}, {r['prompt']!r}): {mode}, closest "
                         f"{100 * r['closest_approach_m']:.1f} cm, final {100 * final:.1f} cm from the goal, "
                         f"{r['steps']} steps")
    tags = "".join([f" clamped to +-{args.clamp:g}" if args.clamp is not None else "",
                    " binary gripper" if args.binary_gripper else "", " oracle turn" if args.oracle_turn else "",
                    f" yaw control {runner.yaw_control}"])
    lines.append(f"{args.checkpoint}{tags} on "
                 f"{'OOD ' if args.ood else ''}validation seeds {args.seeds} ({time.perf_counter() - t0:.0f} s): "
                 + ", ".join(f"{k} {v}" for k, v in counts.most_common()))
    def tally(keys):
        return ", ".join(f"{k}: {by_kind[(k, True)]}/{by_kind[(k, True)] + by_kind[(k, False)]}" for k in keys)
    lines.append(f"success by task kind: {tally(('near', 'stack'))}; by the picked block's shape: "
                 f"{tally(('cube', 'cylinder'))}")
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "a") as f:
            f.write(text + "\n\n")


if __name__ == "__main__":
    main()
