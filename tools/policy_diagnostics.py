"""Three checks that told a failing policy's cause apart (notes/LOG.md).

    python tools/policy_diagnostics.py replay   [--folder runs/data/train] [--episodes 20]
    python tools/policy_diagnostics.py teacher  --checkpoint CKPT [--folder DIR] [--episodes 3]
    python tools/policy_diagnostics.py trace    --checkpoint CKPT --seed S [--execute K]

replay:  re-run each episode's recorded actions open loop in a fresh world; every episode should
         still succeed (if not, the action convention is wrong, not the policy).
teacher: query DiVA at the demonstration's own states (every 5th step) and print its error per
         axis and step against the demonstrated actions, with the demo's own action size.
trace:   run DiVA in closed loop on one scene (executing K actions of each chunk; the paper: 10)
         and print where the gripper is against the picked block, the gripper command, and the
         largest normalised pose input (before the pose floor, a closed-loop tilt read
         as up to 1,800 std and the policy tilted further).
"""
from __future__ import annotations

import argparse

import numpy as np
import torch

from ttlib.policy.inputs import robot_state


def replay(folder: str, n: int) -> None:
    from ttlib.data.episodes import load_folder
    from ttlib.eval.rollout import SuccessWatch, make_world
    from ttlib.sim.tasks import goal_position, sample_episode_spec

    world, ok = make_world(), []
    for ep in load_folder(folder, limit=n, ood=False):
        scene, task = sample_episode_spec(ep.seed, None, world.camera)
        world.reset(scene)
        watch = SuccessWatch(world.block_poses()[task.pick, :3], goal_position(scene, task, world.camera), task.kind)
        for a in ep.actions:
            world.step(a)
            watch.add(world.block_poses()[task.pick, :3])
        drift = 1000 * np.abs(world.ee_pose()[:3] - ep.ee_pose[-1][:3]).max()
        ok.append(watch.scores()["success"])
        print(f"seed {ep.seed}: success {ok[-1]}, final end effector {drift:.3f} mm from the recording")
    print(f"replayed {len(ok)}: {sum(ok)} succeeded")


def teacher(checkpoint: str, folder: str, n: int) -> None:
    from ttlib.data.episodes import load_folder
    from ttlib.policy import load_policy
    from ttlib.policy.goals import even_goal_indices

    model = load_policy(checkpoint)
    for ep in load_folder(folder, limit=n, ood=False):
        frames = torch.from_numpy(ep.frames).permute(0, 3, 1, 2)
        with torch.no_grad():
            goals = model.encode_goals(frames[even_goal_indices(len(frames), model.config.num_goals)][None])
        rows = []
        for t in range(0, len(frames), 5):
            state = robot_state(ep.ee_pose[t:t + 1], ep.finger_width[t:t + 1], model.config.gripper_state)
            chunk = model.predict_chunk(frames[t:t + 1], state, goal_tokens=goals)[0].numpy()
            a = ep.actions[t:t + len(chunk)]
            err = np.abs(chunk[:len(a)] - a)
            rows.append(f"t{t}: {1000 * err[:, :3].mean():.1f}/{1000 * np.abs(a[:, :3]).mean():.1f} mm "
                        f"grip {err[:, 6].mean():.2f}")
        print(f"seed {ep.seed} (error / demo move, per axis and step):", "  ".join(rows))


def trace(checkpoint: str, seed: int, execute: int, steps: int = 120) -> None:
    from ttlib.eval.rollout import episode_info, make_runner, make_world
    from ttlib.sim.tasks import sample_episode_spec

    runner, world = make_runner("diva-oracle", checkpoint), make_world()
    scene, task = sample_episode_spec(seed, None, world.camera)
    info = episode_info(world, scene, task, seed, "frames")
    g = info.demo.gesture["pick_frame"]
    print("demo grasps at step", g, "with the end effector at", np.round(info.demo.ee_pose[g, :3], 3))
    world.reset(scene)
    obs = world.observation()
    runner.reset(scene, task, obs["frame"], info)
    t, before = 0, torch.as_tensor(np.asarray(obs["ee_pose"], np.float32)[:3])
    while t < steps:
        chunk = runner.act(obs)[:execute]
        for a in chunk:
            world.step(a)
            t += 1
        obs = world.observation()
        block = obs["block_poses"][task.pick, :3]
        ee = np.asarray(obs["ee_pose"], np.float32)
        move = (torch.as_tensor(ee[:3]) - before) if runner.config.velocity_state else None
        before = torch.as_tensor(ee[:3])
        z = runner.model.pose_norm.normalize(robot_state(ee, obs["finger_width"], runner.config.gripper_state, move))
        print(f"step {t}: end effector {np.round(obs['ee_pose'][:3], 3)}, minus block (mm) "
              f"{np.round(1000 * (obs['ee_pose'][:3] - block))}, gripper command {chunk[-1, 6]:+.2f}, "
              f"fingers {1000 * obs['finger_width']:.0f} mm, "
              f"largest normalised pose input {float(z.abs().max()):.1f} std (input {int(z.abs().argmax())})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("check", choices=("replay", "teacher", "trace"))
    ap.add_argument("--checkpoint")
    ap.add_argument("--folder", default="runs/data/train")
    ap.add_argument("--episodes", type=int, default=None)
    ap.add_argument("--seed", type=int, default=100)
    ap.add_argument("--execute", type=int, default=10)
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.check != "replay" and not args.checkpoint:
        ap.error(f"{args.check} needs --checkpoint")
    if args.check == "replay":
        replay(args.folder, args.episodes or 20)
    elif args.check == "teacher":
        teacher(args.checkpoint, args.folder, args.episodes or 3)
    else:
        trace(args.checkpoint, args.seed, args.execute)


if __name__ == "__main__":
    main()
