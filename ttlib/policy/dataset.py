"""Training samples for behaviour cloning, cut from recorded demonstrations.

One sample is one moment t of one demonstration:
    obs_image    the frame at t                               (3, H, W) uint8
    ee_pose      the robot state at t: the end-effector pose (7,), with gripper_state the
                 fingers' opening appended (8,), with velocity_state the xyz move over the last
                 chunk (+3; with velocity_noise noised) (ttlib.policy.inputs.robot_state)
    actions      the k actions from t on, the last one repeated past the end     (k, 7)
    action_mask  which of those k are real (False = padding)  (k,)
    goal_frames  N frames of the whole demonstration, one per group (temporal noise)  (N, 3, H, W)
    text_tokens, text_mask   (ACT + language) the instruction's MiniLM tokens
    gesture_image            (ACT + gesture) the two recorded gesture points, drawn
    grasp_yaw, grasp_yaw_mask  (with ``grasp_yaw_labels = True``) the demonstration's grasp yaw as
                 (cos 4 yaw, sin 4 yaw), the same at every t; mask False if the fingers never close
Past the end the robot should stop changing what it does, so padding repeats the last action; the
mask keeps those steps out of the loss all the same.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from .action_frame import check_frame, hand_to_start
from .gesture_input import gesture_image
from .goals import even_goal_indices, temporal_noise_goal_indices
from .inputs import chunk_motion, robot_state


def grasp_yaw_label(poses, actions) -> torch.Tensor:
    """(cos 4 yaw, sin 4 yaw, valid) of a demonstration: the hand's yaw about the world's z when the
    gripper is first commanded closed (the expert turned to the block before that); valid 0 if never."""
    from ttlib.sim.transforms import yaw_of

    closing = np.flatnonzero(np.asarray(actions)[:, 6] < 0)
    if not len(closing):
        return torch.tensor([1.0, 0.0, 0.0])
    yaw = yaw_of(np.asarray(poses)[int(closing[0]), 3:7])
    return torch.tensor([np.cos(4 * yaw), np.sin(4 * yaw), 1.0], dtype=torch.float32)


def _get(ep, name):
    """A field of an episode: an Episode object (attributes) or a dict."""
    return ep[name] if isinstance(ep, dict) else getattr(ep, name)


def _has(ep, name) -> bool:
    return name in ep if isinstance(ep, dict) else hasattr(ep, name)


class PolicyDataset:
    def __init__(self, episodes: list, kind: str = "diva", chunk: int = 10, num_goals: int = 8,
                 temporal_noise: bool = True, prompt_field: str = "prompt", text_len: int = 24,
                 gripper_state: bool = False, velocity_state: bool = False,
                 velocity_noise: float = 0.0, action_frame: str = "hand"):
        if not episodes:
            raise ValueError("PolicyDataset needs at least one episode")
        self.kind, self.chunk, self.num_goals = kind, chunk, num_goals
        self.temporal_noise = temporal_noise
        if velocity_noise < 0 or (velocity_noise and not velocity_state):
            raise ValueError(f"velocity_noise must be >= 0 and needs velocity_state, got {velocity_noise}")
        self.velocity_noise = float(velocity_noise)
        self.action_frame = check_frame(action_frame)
        self.frames, self.actions, self.poses, self.grasp_yaws = [], [], [], []
        # per episode, an imagined plan to use as goal frames instead of the demo's own (set_plan_goals)
        self.plan_goals: list = [None] * len(episodes)
        self.plan_goal_p = 0.0
        self.keys = [(_get(ep, "seed") if _has(ep, "seed") else None,
                      _get(ep, "deictic_prompt") if _has(ep, "deictic_prompt") else None) for ep in episodes]
        self.grasp_yaw_labels = False      # train_policy turns it on for a policy with a grasp-yaw head
        for ep in episodes:
            frames = torch.as_tensor(np.asarray(_get(ep, "frames")))
            if frames.dim() != 4 or frames.shape[-1] != 3 or frames.dtype != torch.uint8:
                raise ValueError(f"episode frames must be (L, H, W, 3) uint8, got {tuple(frames.shape)} "
                                 f"{frames.dtype}")
            # (L, 3, H, W) as a view of the loaded array, not a copy: 3,800 episodes would
            # otherwise need twice their ~5 GB while the dataset is built (batches copy anyway)
            self.frames.append(frames.permute(0, 3, 1, 2))
            pose = np.asarray(_get(ep, "ee_pose"))
            acts = np.asarray(_get(ep, "actions"))
            self.grasp_yaws.append(grasp_yaw_label(pose, acts))
            if action_frame == "start":      # ttlib.policy.action_frame: translations that do not turn
                acts = hand_to_start(acts, pose[:len(acts), 3:7])
            self.actions.append(torch.as_tensor(acts, dtype=torch.float32))
            width = np.asarray(_get(ep, "finger_width")) if gripper_state else None
            motion = chunk_motion(pose, chunk) if velocity_state else None
            self.poses.append(robot_state(pose, width, gripper_state, motion))
        # Every (episode, t) pair is one sample.
        self.index = [(e, t) for e, a in enumerate(self.actions) for t in range(len(a))]
        self.text_tokens = self.text_mask = self.gestures = None
        if kind in ("act_vl", "act_vlg"):
            from ttlib.text import encode_tokens

            self.text_tokens, self.text_mask = encode_tokens([_get(ep, prompt_field) for ep in episodes],
                                                             max_length=text_len)
        if kind == "act_vlg":
            hw = tuple(self.frames[0].shape[-2:])
            self.gestures = [gesture_image(hw, _get(ep, "gesture")["pick_px"], _get(ep, "gesture")["place_px"])
                             for ep in episodes]

    @classmethod
    def from_folder(cls, folder: str | Path, limit: int | None = None, ood: bool | None = False,
                    **kwargs) -> "PolicyDataset":
        """The episodes of a folder (episode_*.npz + manifest.json), via ttlib.data.episodes.
        By default out-of-distribution scenes are left out: the policy never trains on them."""
        from ttlib.data.episodes import load_folder

        episodes = load_folder(folder, limit=limit, ood=ood)
        if not episodes:
            raise ValueError(f"{folder} lists no episodes with ood={ood}")
        return cls(episodes, **kwargs)

    def __len__(self) -> int:
        return len(self.index)

    def all_actions(self) -> torch.Tensor:
        return torch.cat(self.actions)

    def all_poses(self) -> torch.Tensor:
        return torch.cat(self.poses)

    def set_plan_goals(self, plans: dict, p: float) -> int:
        """Goal frames from imagined plans: ``plans`` maps an episode's (seed, deictic prompt) to its
        plan, (T, H, W, 3) uint8 frames a video model imagined from the episode's first frame; with
        probability ``p`` a drawn plan's goals are N of them (evenly spaced, as the rollout runner
        takes them) instead of the demo's own frames. The labels stay the expert's actions. Returns
        how many episodes got a plan."""
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"the plan-goal probability must be in [0, 1], got {p}")
        if self.kind != "diva":
            raise ValueError(f"plan goals are DiVA's goal frames; a {self.kind} policy has none")
        H, W = self.frames[0].shape[-2:]
        found = 0
        for e, key in enumerate(self.keys):
            plan = plans.get(key)
            if plan is None:
                continue
            plan = torch.as_tensor(np.asarray(plan))
            if plan.dim() != 4 or tuple(plan.shape[1:]) != (H, W, 3) or plan.dtype != torch.uint8:
                raise ValueError(f"the plan of episode {key} must be (T, {H}, {W}, 3) uint8, got "
                                 f"{tuple(plan.shape)} {plan.dtype}")
            idx = even_goal_indices(len(plan), self.num_goals)
            self.plan_goals[e] = plan[idx].permute(0, 3, 1, 2).contiguous()
            found += 1
        self.plan_goal_p = float(p)
        return found

    def draw_goals(self, episode: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """One plan's goals for a sample of ``episode``: frame indices into the demo, or, with
        probability ``plan_goal_p`` where the episode has an imagined plan, that plan's frames."""
        plan = self.plan_goals[episode]
        # no plan, or p = 0: no draw at all, so the demo goals come out as without plans
        if plan is not None and self.plan_goal_p > 0 and float(torch.rand((), generator=generator)) < self.plan_goal_p:
            return plan
        return self.goal_indices(episode, generator)

    def goal_indices(self, episode: int, generator: torch.Generator | None = None) -> torch.Tensor:
        L = len(self.frames[episode])
        if self.temporal_noise:
            return temporal_noise_goal_indices(L, self.num_goals, generator)
        return even_goal_indices(L, self.num_goals)

    def _state(self, e: int, t: int, generator=None) -> torch.Tensor:
        """The robot state of sample (e, t), its last three numbers (the move) noised if asked."""
        state = self.poses[e][t]
        if not self.velocity_noise:
            return state
        noise = torch.randn(3, generator=generator) * self.velocity_noise
        return torch.cat([state[:-3], state[-3:] + noise])

    def item(self, i: int, generator: torch.Generator | None = None) -> dict:
        """Sample i; the goal frames' temporal noise is drawn from `generator`."""
        e, t = self.index[i]
        return self._item_at(e, t, None, generator)

    def __getitem__(self, i: int) -> dict:
        return self.item(i)

    def sample(self, batch_size: int, generator: torch.Generator | None = None) -> dict:
        """A random batch (stacked dict); every draw comes from `generator`, so it repeats exactly.
        This is the `sample(batch_size, generator)` callable that ttlib.train.fit accepts.

        With ``samples_per_plan = g > 1`` the batch holds ``batch_size / g`` episodes, g timesteps of
        each sharing one draw of goal frames, and ``goal_group`` says which samples share a plan: DiVA
        then encodes each plan's goal frames once, which is most of a training step's cost (an ACT
        baseline draws g timesteps of each episode the same way and encodes its gesture image once).

        With ``start_samples = (n, w)`` (n < g), n of each plan's g timesteps are drawn from the
        episode's first w steps instead of all of it. The expert turns the gripper to a cube's yaw
        in its first ~3 steps only, so uniform draws hold a turn in ~3% of samples and the policy
        learned never to turn (measured: a predicted turn of 0.000 rad where the demos turn 0.33).
        """
        g = max(1, int(getattr(self, "samples_per_plan", 1)))
        n_start, window = getattr(self, "start_samples", None) or (0, 1)
        if n_start and (g == 1 or not 0 < n_start < g or window < 1):
            raise ValueError(f"start_samples (n, w) needs samples_per_plan g > n >= 1 and w >= 1; "
                             f"got {(n_start, window)} with g = {g}")
        if g == 1:
            idx = torch.randint(0, len(self), (batch_size,), generator=generator)
            items = [self.item(int(i), generator) for i in idx]
            return {k: torch.stack([it[k] for it in items]) for k in items[0]}
        items, groups = [], []
        anchors = torch.randint(0, len(self), ((batch_size + g - 1) // g,), generator=generator)
        for a, i in enumerate(anchors):
            e, _ = self.index[int(i)]
            goals = self.draw_goals(e, generator) if self.kind == "diva" else None
            L = len(self.actions[e])
            ts = torch.randint(0, L, (g - n_start,), generator=generator)
            if n_start:
                ts = torch.cat([torch.randint(0, min(window, L), (n_start,), generator=generator), ts])
            for t in ts:
                items.append(self._item_at(e, int(t), goals, generator))
                groups.append(a)
        items, groups = items[:batch_size], groups[:batch_size]
        out = {k: torch.stack([it[k] for it in items]) for k in items[0]}
        out["goal_group"] = torch.tensor(groups)
        return out

    def _item_at(self, e: int, t: int, goals: torch.Tensor | None, generator=None) -> dict:
        """Timestep t of episode e; a DiVA sample's goal frames are ``goals`` (drawn here if None):
        indices into the episode's frames, or a plan's own (N, 3, H, W) uint8 frames."""
        acts = self.actions[e]
        steps = torch.arange(t, t + self.chunk)
        out = {
            "obs_image": self.frames[e][t],
            "ee_pose": self._state(e, t, generator),
            "actions": acts[steps.clamp(max=len(acts) - 1)],     # repeat the last action past the end
            "action_mask": steps < len(acts),
        }
        if self.kind == "diva":
            goals = self.draw_goals(e, generator) if goals is None else goals
            out["goal_frames"] = goals if goals.dtype == torch.uint8 else self.frames[e][goals]
        self._add_grasp_yaw(out, e)
        if self.text_tokens is not None:
            out["text_tokens"], out["text_mask"] = self.text_tokens[e], self.text_mask[e]
        if self.gestures is not None:
            out["gesture_image"] = self.gestures[e]
        return out

    def _add_grasp_yaw(self, out: dict, e: int) -> None:
        if self.grasp_yaw_labels:
            out["grasp_yaw"], out["grasp_yaw_mask"] = self.grasp_yaws[e][:2], self.grasp_yaws[e][2] > 0
