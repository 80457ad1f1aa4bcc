import sys
sys.path.insert(0, "tools")
from nbbuild import write

C = []
md = lambda s: C.append(("md", s))
code = lambda s: C.append(("code", s))

md(r"""
# 05 · DiVA: from a video plan to robot actions

A video plan is only useful if something turns it into actions. The paper's **DiVA** (Diffusion
Video to Action) is a behaviour-cloning transformer: it looks at the live camera frame and the
end-effector pose, cross-attends to the frames of the plan, and outputs a **chunk** of $k = 10$
actions that the robot executes open loop before asking again (paper: "Video-Conditioned Behavioral
Cloning" and "DiVA Model Implementation Details").

The pieces, each built in `ttlib.policy`:

1. a **ResNet-18** (written by the course, trained from scratch) turns a 64 x 96 frame into an
   8 x 12 feature map, as the paper's ResNet does for 256 x 384;
2. **TokenLearner** shrinks each map's 96 vectors to 16 tokens;
3. the goal frames get **sinusoidal temporal encodings** (where in the plan they are);
4. an **encoder** (self-attention over the observation's tokens + a pose token, cross-attention to the
   goal tokens) and a **decoder** over $k$ fixed sinusoidal queries, then one MLP head per action;
5. an **L1 loss** on normalised actions. Training uses ground-truth goal frames, with **temporal noise**.

At the end the policy runs in the tabletop world in closed loop, given the ground-truth frames of the
scene's demonstration as its plan (the *oracle plan*); notebook 06 swaps in imagined plans.
""")
code(r"""
import numpy as np
import torch
import matplotlib.pyplot as plt
import pandas as pd
from IPython.display import display

from ttlib import checks, config
from ttlib.data import episodes
from ttlib.policy import (DiVA, PolicyConfig, PolicyDataset, TokenLearner, count_parameters,
                          describe_shapes, even_goal_indices, temporal_noise_goal_indices, train_policy)
from ttlib.widgets.video import filmstrip, videos_html

P = config.profile()
torch.manual_seed(0)
print("profile:", P.name, "| policy sizes:", P.policy)
sample = episodes.load_folder(episodes.sample_episodes_dir(), ood=False)
print(len(sample), "in-distribution sample episodes")
""")
md(r"""
## 1 · The architecture as a table of shapes

One forward pass of this profile's DiVA on a batch of two training samples, stage by stage:
""")
code(r"""
cfg = PolicyConfig.from_profile("diva")
ds = PolicyDataset(sample, kind="diva", chunk=cfg.chunk, num_goals=cfg.num_goals, gripper_state=cfg.gripper_state)
batch = ds.sample(2, torch.Generator().manual_seed(0))
model = DiVA(cfg)
model.fit_normalizers(ds.all_actions(), ds.all_poses())
display(pd.DataFrame(describe_shapes(model, batch), columns=["stage", "shape"]))
print(f"{count_parameters(model) / 1e6:.2f} M parameters")
""")
md(r"""
## 2 · TokenLearner

TokenLearner (Ryoo et al.; v1.1, as RT-1 uses it) learns *where to look*. For features
$X \in \mathbb{R}^{hw \times C}$, a small MLP scores every position once per token:

$$A = \operatorname{softmax}_{\text{positions}}\big(\mathrm{MLP}(\mathrm{LayerNorm}(X))^\top\big) \in \mathbb{R}^{S \times hw},
\qquad T = A\,X \in \mathbb{R}^{S \times C}.$$

Each row of $A$ sums to one, so each token is a weighted average of the (un-normalised) features.

**Exercise 1.** Write the forward pass, given the module's `norm` (LayerNorm) and `score` (the MLP
to $S$ scores). Return the tokens and the attention maps.
""")
code(r"""
def tokenlearner_forward(features, norm, score):
    '''features [B, h*w, C] -> (tokens [B, S, C], attention [B, S, h*w]).'''
    ### BEGIN SOLUTION
    logits = score(norm(features))            # [B, h*w, S]
    attn = logits.transpose(1, 2).softmax(-1)   # softmax over positions
    return attn @ features, attn
    ### END SOLUTION
""")
code(r"""
tl = TokenLearner(dim=32, num_tokens=16, hidden=64)
cases = [(torch.randn(2, 96, 32), tl.norm, tl.score), (torch.randn(1, 6, 32) * 5, tl.norm, tl.score)]
with torch.no_grad():
    checks.check(tokenlearner_forward, lambda f, n, s: tl(f), cases, name="tokenlearner_forward")
""")
code(r"""
# Where does an (untrained, then trained) TokenLearner look? Its 16 maps on one frame.
def show_maps(model, frame, title):
    with torch.no_grad():
        model.eval()
        obs = torch.as_tensor(frame).permute(2, 0, 1)[None]
        g = batch["goal_frames"][:1]
        model(obs, batch["ee_pose"][:1], g)
    maps = model.last_attention["obs"][0].view(-1, 8, 12)
    fig, axes = plt.subplots(2, 9, figsize=(13, 2.4))
    axes[0, 0].imshow(frame); axes[1, 0].imshow(frame)
    for i, ax in enumerate(axes[:, 1:].flat):
        ax.imshow(frame); ax.imshow(maps[i].numpy(), cmap="magma", alpha=0.6, extent=(0, 96, 64, 0))
    for ax in axes.flat: ax.axis("off")
    fig.suptitle(title)

frame = sample[0].frames[len(sample[0]) // 3]
show_maps(model, frame, "untrained: 16 attention maps over the 8 x 12 feature grid")
""")
md(r"""
## 3 · Goal frames with temporal noise

The plan a video model imagines always has the same number of frames, while demonstrations differ in
length. DiVA trains on $N$ ground-truth frames of the demonstration; with **temporal noise** it cuts
the demonstration of length $L$ into $N$ equal groups $[\lfloor iL/N \rfloor, \lfloor (i+1)L/N \rfloor)$
and draws one frame uniformly from each, so it never relies on a goal frame sitting at an exact time.

**Exercise 2.** Write `noisy_goal_indices(length, n, generator)`: one uniform draw per group, sorted
(assume `length >= n`). Use `torch.rand(n, generator=generator)` for the draws, in group order.
""")
code(r"""
def noisy_goal_indices(length, n, generator=None):
    '''N frame indices, one drawn uniformly from each of N equal groups of [0, length).'''
    ### BEGIN SOLUTION
    bounds = torch.div(torch.arange(n + 1) * length, n, rounding_mode="floor")
    u = torch.rand(n, generator=generator)
    return (bounds[:-1] + (u * (bounds[1:] - bounds[:-1])).long()).clamp(max=length - 1)
    ### END SOLUTION
""")
code(r"""
# Each side gets its own generator with the same seed, so both see the same random numbers.
seeded = lambda fn: (lambda L, n, seed: fn(L, n, torch.Generator().manual_seed(seed)))
cases = [(80, 8, 0), (97, 8, 1), (55, 4, 2), (10, 10, 3)]
checks.check(seeded(noisy_goal_indices), seeded(temporal_noise_goal_indices), cases, name="noisy_goal_indices")
""")
code(r"""
ep = sample[1]
L, N = len(ep), cfg.num_goals
g = torch.Generator().manual_seed(0)
fig, ax = plt.subplots(figsize=(8, 1.8))
for r in range(6):
    ax.scatter(temporal_noise_goal_indices(L, N, g), [r] * N, s=15, c="C1")
ax.scatter(even_goal_indices(L, N), [-1] * N, s=25, c="C0", label="evenly spaced (test time)")
for b in torch.div(torch.arange(N + 1) * L, N, rounding_mode="floor"): ax.axvline(b, c="grey", lw=0.5)
ax.set_yticks([]); ax.set_xlabel("frame"); ax.legend(loc="upper right", fontsize=7)
ax.set_title("six draws with temporal noise (orange), one per group")
filmstrip(ep.frames, indices=even_goal_indices(L, N).tolist(), titles=[f"goal {i}" for i in range(N)]);
""")
md(r"""
## 4 · Training

`train_policy` builds the dataset (every timestep of every demonstration is a sample: the frame, the
pose, the next $k$ actions, $N$ goal frames with temporal noise) and trains with `ttlib.train.fit`.
The loss is L1 between predicted and demonstrated actions, each normalised by the training data's
mean and standard deviation. The pose input is normalised the same way, with a **floor** on the std:
the demonstrations never tilt the gripper, so two quaternion components are constant to 1e-4, and
dividing by that turned a closed-loop tilt of 0.02 into 200 std of input the policy had never seen
(it then tilted further). Fixing the floor at 1e-2, with the same weights, raised the shipped
policy's place success from 0.16 to 0.22 in distribution and from 0.10 to 0.25 out of it (100 + 100
test scenes). The same holds for the actions: the expert's roll and pitch commands vary by
about 5e-5 rad, so normalised they are noise, and the loss leaves out every dimension whose std is
below `constant_action_std` (1e-3; `model.varying_actions()` says which), and a chunk holds them at
their mean.

The floor is not the end of it. When the fingers close on a block off its centre (here 16 mm off
and 27 mm high), the gripper tilts by about 0.1, and even over a floor of 1e-2 that reads as 11 std,
on inputs that in the demonstrations never moved more than 0.0025. The policy, seeing a state it
never saw, let go and rose for 60 steps (`python tools/policy_diagnostics.py trace --seed 1000044`,
a validation scene). An input that never varied in training carried no information there, and in
closed loop it carries only disturbances, so the pose normaliser **holds** it: every component
whose std sits at the floor always reads 0, its training value (`pose_norm.held` says which). In the
same scene, same weights, the hand now keeps its grip and carries the block across the table. Over
100 validation scenes the hold raised the shipped DiVA's placed count from 75 to 83; on the first 50
the "no grasp" failures (section 5) fell from 5 to 1.

The pose token reads more than the pose: with `gripper_state` (on in every profile) the fingers'
opening is appended to it (`ttlib.policy.inputs.robot_state`, the same function for training
samples and closed-loop observations), as Bridge's robot state, which the paper's DiVA reads,
carries the gripper. Without it a 64 x 96 frame cannot say whether the hand is about to grasp or has
just grasped (the fingers are a few pixels). Measured with `tools/gripper_probe.py` on the same
batches: after 750 steps the training loss is 0.456 with it and 0.574 without, and the held-out L1
of the gripper command falls from 0.65 to 0.29; the translation errors (about 0.65 std) stay where
they were, and they are what the policy still gets wrong most.

The robot state also carries the hand's **motion**: with `velocity_state` (on in the laptop profile)
the xyz move since the policy's previous query joins it (`ttlib.policy.inputs.chunk_motion` for a
training sample, `MotionMemory` in the closed loop; a test checks that the two agree). A still frame
cannot tell an arm on its way down from one on its way up. Clean, this input is a trap the course
measured: the last move predicts the next chunk so well that the policy copies it and looks at no
image (its loss did not change when the frames or the plan were swapped between samples), and in
closed loop it reached no block (0 of 100 validation scenes). This is *causal confusion* (de Haan et
al., 2019), the copycat problem of behaviour cloning with history. With `velocity_noise` (5 cm of
Gaussian noise on the move, in training samples only) the move is a hint and no longer an answer,
and the images are needed again: the same three-phase recipe placed **75 of 100** validation scenes
(picked 79), against 27 for the earlier DiVA that had no motion input and 1 for the recipe with the
fingers alone (a shorter run; notes/STATUS.md, sessions 7 to 9).

Here a short run on the shipped sample; `python -m ttlib reproduce --stages
record_train,record_perturbed,train_diva` trains the laptop model in three phases on 400
demonstrations, the last with 600 perturbed ones beside them (section 6 says why).
""")
code(r"""
steps = 40 if P.name == "ci" else 400
res = train_policy("diva", sample, steps=steps, progress=True)
res.plot(title=f"DiVA ({P.name} profile), {steps} steps");
held = res.model.pose_norm.held
print("pose inputs held at their training value:", held.nonzero().flatten().tolist(), "of", held.numel(),
      "(the two quaternion components the demonstrations never tilt)")
""")
code(r"""
from pathlib import Path
shipped = config.DATA_SAMPLES / "checkpoints" / "diva" / "checkpoint.pt"
use_shipped = P.name != "ci" and shipped.exists()   # the ci profile's sizes differ from the laptop's
if use_shipped:
    import json
    info = json.loads(shipped.with_suffix(".json").read_text())
    from ttlib.policy import load_policy
    trained = load_policy(shipped)
    print("shipped DiVA:", info["train_config"]["steps"], "steps in its last phase,",
          round(info["metrics"].get("train_wall_time_s", info["wall_time_s"]) / 60, 1), "min of training in all")
    plt.figure(figsize=(5, 3)); plt.plot(torch.load(shipped, weights_only=True)["losses"], lw=0.5)
    plt.yscale("log"); plt.title("shipped DiVA's training loss"); plt.xlabel("step")
    show_maps(trained, frame, "trained: the maps pick out the arm and the blocks")
else:
    trained = res.model
    print("using the model just trained (the ci profile, or no shipped checkpoint yet)")
""")
md(r"""
## 5 · Closed loop, with the oracle plan

`ttlib.eval.rollout` runs a policy in the world: query a chunk, execute its 10 actions open loop, query
again, for up to 250 steps, stopping 5 steps after the first success (the paper's protocol). The
oracle plan is $N$ evenly spaced frames of the scene's own expert demonstration.

A success rate says how often; a failed episode's *mode* says what to fix. `ttlib.eval.failures`
names it from the episode's record: **wrong block** (another block was lifted: the plan was misread),
**no reach** (the gripper never came within 2 cm of the block it should pick: where it goes is wrong),
**no grasp** (it came that close but never lifted the block: the last centimetres or the gripper's
timing), **misplaced** (picked, but never brought within the place tolerance).
""")
code(r"""
from ttlib.eval.failures import failure_mode
from ttlib.eval.rollout import make_runner, rollout_episode

runner = make_runner("diva-oracle", checkpoint=shipped) if use_shipped else None
test0, ood0 = config.seed_range("test")[0], config.seed_range("ood_test")[0]
videos, captions = [], []
if runner is not None:
    n = 1 if P.name == "ci" else 3
    for seed, ood in [(test0 + i, False) for i in range(n)] + [(ood0 + i, True) for i in range(n)]:
        r = rollout_episode(runner, seed, ood=ood, max_steps=60 if P.name == "ci" else 250, record_video=True)
        videos.append(r["frames"]); captions.append(f"{'OOD ' if ood else ''}seed {seed}: {r['prompt']} -> "
                                                    f"pick {r['pick']}, place {r['success']} ({failure_mode(r)})")
    display(videos_html(videos, captions, fps=10, scale=2))
""")
md(r"""
## 6 · Coming back to the path: perturbed demonstrations

A policy is never exact. DiVA executes each chunk of 10 actions open loop, so a small bias in a chunk
leaves the arm about a centimetre from where the demonstration was after one chunk (we measured
10 mm after the first chunk of a training scene). The scripted demonstrations never visit such
states, so the policy has never seen what to do there: it errs more, and drifts. This is behaviour
cloning's *compounding error*.

**DART** (Laskey et al., 2017) fixes it at the source. While recording, the world executes the expert's
action *plus noise*, but the episode records the expert's *clean* action:

$$s_{t+1} = f\big(s_t,\; \pi^*(s_t) + \epsilon_t\big), \qquad \mathcal{D} = \{(s_t,\ \pi^*(s_t))\}.$$

The expert acts in closed loop, so its label in a perturbed state is the way back to its plan. The
noise imitates a chunked policy's error: a drift held for 10 steps plus a little per-step jitter, on
the translation only (never while the fingers close or open). `ttlib.sim.perturb` has it;
`python -m ttlib data record --kind perturbed` records such demonstrations, and DiVA's last training
phase uses them beside the clean ones.
""")
code(r"""
from ttlib.eval.rollout import make_world
from ttlib.sim.demo import run_expert_episode
from ttlib.sim.perturb import NoiseSettings

world = make_world()
seed = 300000                      # the perturbed demonstrations' seed range starts here
clean, _ = run_expert_episode(world, seed, render=False)
noisy, why = run_expert_episode(world, seed, render=False, noise=NoiseSettings())
world.close()
print("perturbed demonstration:", "kept" if why is None else f"dropped ({why})", "|", noisy.prompt)
fig, axes = plt.subplots(1, 2, figsize=(10, 3))
for ep, name in [(clean, "clean"), (noisy, "perturbed")]:
    axes[0].plot(ep.ee_pose[:, 1], ep.ee_pose[:, 0], label=name)
    axes[1].plot(ep.ee_pose[:, 2], label=name)
axes[0].set_xlabel("y (m)"); axes[0].set_ylabel("x (m)"); axes[0].set_title("gripper, seen from above")
axes[1].set_xlabel("step"); axes[1].set_ylabel("z (m)"); axes[1].set_title("gripper height")
axes[0].legend(); fig.tight_layout()
""")
md(r"""
**Exercise 3.** How far from the clean path does the perturbed one go? Write `off_path(path,
reference)`: for every point of `path` (n, 3), the distance to the nearest point of `reference`
(m, 3), as an (n,) array.
""")
code(r"""
def off_path(path, reference):
    '''(n,) distances from each point of path to the nearest point of reference.'''
    ### BEGIN SOLUTION
    return np.linalg.norm(path[:, None, :] - reference[None, :, :], axis=2).min(axis=1)
    ### END SOLUTION
""")
code(r"""
def off_path_reference(path, reference):
    return np.array([min(np.linalg.norm(p - q) for q in reference) for p in path])

rng = np.random.default_rng(0)
cases = [(rng.normal(size=(5, 3)), rng.normal(size=(7, 3))), (np.zeros((1, 3)), np.eye(3))]
done = checks.check(off_path, off_path_reference, cases, name="off_path")
d = 1000 * (off_path if done else off_path_reference)(noisy.ee_pose[:, :3], clean.ee_pose[:, :3])
print(f"off the clean path: median {np.median(d):.1f} mm, 90th percentile {np.percentile(d, 90):.1f} mm, "
      f"max {d.max():.1f} mm")
""")
md(r"""
## 7 · What the failure table did not say: the cubes

Counted by the *picked block's shape* instead of by failure mode, the phase-5 DiVA's 200 validation
scenes (session 13, `tools/failure_modes.py`) split sharply: it placed **every one of the 114
cylinders** and 68 of the 86 cubes, and the cubes failed more the more they were turned: 27 of 29
placed with the cube's yaw (modulo 90 degrees) under 15 degrees, 26 of 31 between 15 and 30, 15 of
26 between 30 and 45. The expert turns the gripper to a cube's yaw before it grasps (so the fingers
close on two faces); the policy **never turned**: in all 86 cube scenes its gripper's yaw when the
fingers closed was within 0.7 degrees of where it started. A finger pair closing on a 40-degree cube
meets its edges, and the cube slips or squirts away.

Why would a policy trained on thousands of turns never turn? Two reasons, both worth knowing.

**The L1 loss fits a median.** For actions $a$ that the policy cannot tell apart from what it sees,
the constant that minimises the mean absolute error is their median, not their mean:

$$\arg\min_c\; \mathbb{E}\,|a - c| = \operatorname{median}(a), \qquad \arg\min_c\; \mathbb{E}\,(a - c)^2 = \mathbb{E}\,a.$$

The expert turns in the first two to five steps of an episode and again on its way home, so only
~4% of the recorded steps hold a turn (the sample episodes below). Unless the image makes the turning
steps stand out, their median is exactly 0, and an L1 policy sits there.

**The translation is in the hand's frame.** The world's $(dx, dy, dz)$ move the end effector in its own
frame (`ttlib.sim.robot`), which turns with the hand. After the expert has turned by the cube's yaw
$\psi$, its recorded $(dx, dy)$ are rotated by $\psi$: the same move over the table has other
numbers in a cube's demonstration than in a cylinder's. A policy that does not read $\psi$ averages
labels that disagree. `ttlib.policy.action_frame` offers the other choice: translations in the frame
of the hand's *start* pose, which does not turn,

$$a^{\text{start}}_{xyz} = R_{\text{start}}^{\top} R(q_t)\, a^{\text{hand}}_{xyz},$$

each executed step turned back into the hand's frame with the pose it is executed from.
""")
code(r"""
from ttlib.policy.action_frame import hand_to_start

turning = sum(int((np.abs(ep.actions[:, 5]) > 0.01).sum()) for ep in sample)
steps_all = sum(len(ep.actions) for ep in sample)
print(f"{turning} of {steps_all} recorded steps turn the gripper ({100 * turning / steps_all:.1f}%)")
ep = max(sample, key=lambda e: int((np.abs(e.actions[:12, 5]) > 0.01).sum()))   # the longest first turn
start = hand_to_start(ep.actions, ep.ee_pose[:len(ep.actions), 3:7])
fig, axes = plt.subplots(1, 2, figsize=(10, 3))
axes[0].plot(ep.actions[:, 5], label="dyaw (rad)")
axes[0].set_xlabel("step"); axes[0].set_title(f"the turns of one demo: {ep.prompt!r}", fontsize=9)
for i, name in ((0, "dx"), (1, "dy")):
    axes[1].plot(1000 * ep.actions[:, i], label=f"{name}, hand frame")
    axes[1].plot(1000 * start[:, i], "--", label=f"{name}, start frame")
axes[1].set_xlabel("step"); axes[1].set_ylabel("mm per step"); axes[1].set_title("the same moves in two frames")
for a in axes:
    a.legend(fontsize=7)
fig.tight_layout()
""")
md(r"""
**Exercise 4.** Write `best_constant_l1(values)`: the single number $c$ that minimises the mean of
$|v - c|$ over an array of values. Then see what it is for the recorded turns of the sample
episodes, against the mean.
""")
code(r"""
def best_constant_l1(values):
    '''The constant c that minimises mean(|values - c|).'''
    ### BEGIN SOLUTION
    return float(np.median(values))
    ### END SOLUTION
""")
code(r"""
def best_constant_l1_reference(values):
    grid = np.unique(np.asarray(values, float))                  # the optimum lies on a data point
    return float(grid[np.argmin([np.abs(values - c).mean() for c in grid])])

rng = np.random.default_rng(1)
cases = [(rng.normal(size=9),), (np.array([0.0] * 7 + [5.0, 5.0]),), (np.array([2.0]),)]   # odd sizes: one median
done = checks.check(best_constant_l1, best_constant_l1_reference, cases, name="best_constant_l1")
turns = np.concatenate([ep.actions[:, 5] for ep in sample])
c = (best_constant_l1 if done else best_constant_l1_reference)(turns)
print(f"recorded dyaw: best constant under L1 {c:+.4f} rad, under L2 (the mean) {turns.mean():+.4f}; "
      f"the turning steps alone: mean |dyaw| {np.abs(turns[np.abs(turns) > 0.01]).mean():.3f} rad")
""")
md(r"""
What session 13 tried on top of the phase-5 weights, each measured on the same 200 validation
scenes (in distribution / OOD, 100 each; phase 5: 91 / 91) and with `tools/yaw_probe.py` (the
predicted turn on the demonstrations' turning chunks; the expert's is 0.33 rad):

| fine-tune from phase 5 | predicted turn | placed |
|---|---|---|
| 2,000 steps, a quarter of each batch from the first 4 steps of its episode | 0.000 rad | (not run) |
| + a squared error on the yaw beside the L1 (weight 0.1) | 0.000 rad | (not run) |
| a squared error *instead of* the L1 on the yaw (weight 0.1), 800 steps | 0.015 rad | (not run) |
| the same (weight 0.3), + 2,000 demonstrations with the **delayed turn** (`--kind perturbed_turn`: the turn executed up to 20 steps late, the expert's turn recorded), 2,000 steps | 0.021 rad | 89 / 86 |
| translations in the start frame, 3,000 steps | 0.000 rad | 92 / 88 |
| *the policy's own steps with the turn forced to the cube's yaw* | (forced) | 75 / 74 |
| *the start-frame policy with the turn forced to the cube's yaw* | (forced) | **98 / 97** |

None of them taught the turn. The two forced rows (a diagnostic that reads the block's true yaw, not
a method) say what the turn is worth and why the frame matters: forced on the hand-frame policy it
*hurts* (a policy that learned to move without turning issues its moves for an unturned hand, and
in the hand's frame a turned hand sends them elsewhere); forced on the start-frame policy it places
98 and 97 of 100, every in-distribution cube included. So the gap to the targets is one thing the
policy does not learn: the turn. A turn that was never learned while the image features formed is
not learned in a few thousand steps afterwards; the next thing to try is the whole recipe from
scratch in the start frame, with the turn in the data from the first step.
""")
md(r"""
## 8 · Teaching the turn: a grasp-yaw head

The turn is rare among the *actions*, but the yaw it turns to is not rare among the *facts* of a
demonstration: every step of a cube's demonstration shares one grasp yaw $\psi$, the hand's yaw about
the table's vertical when the expert's fingers first close. So give DiVA a second output: a small MLP
on the mean of the encoder's output (which has already cross-attended to the plan, so it knows which
block is meant) predicts $\psi$ at every sample, with its own squared error beside the action loss.

A cube looks the same turned by 90 degrees, so $\psi$ and $\psi + 90°$ must get one label; the head
predicts the point on a circle that goes round four times as fast,

$$h_\theta \approx \big(\cos 4\psi,\; \sin 4\psi\big), \qquad
\mathcal{L} = \mathcal{L}_{L1}(\text{actions}) + \lambda\, \big\lVert h_\theta - (\cos 4\psi, \sin 4\psi) \big\rVert^2,$$

and $\psi$ comes back as $\tfrac14 \operatorname{atan2}(h_2, h_1)$, in $(-45°, 45°]$: the turn nearest
to the start, as the expert chooses it. With `PolicyConfig(grasp_yaw_head=True, yaw_control="head")`
the rollout reads the head once, at the episode's first query (the scene untouched), and each
executed step turns the hand towards that yaw at the expert's rate (0.15 rad a step); everything
else comes from the chunk. The labels of the sample episodes (`ttlib.policy.dataset.grasp_yaw_label`):
""")
code(r"""
from ttlib.policy.dataset import grasp_yaw_label

labels = np.stack([grasp_yaw_label(ep.ee_pose, ep.actions).numpy() for ep in sample])
psi = np.degrees(np.arctan2(labels[:, 1], labels[:, 0]) / 4)
turned = np.abs(psi) > 1
fig, ax = plt.subplots(figsize=(5, 2.5))
ax.hist(psi, bins=18, range=(-45, 45))
ax.set_xlabel("grasp yaw psi (degrees)")
ax.set_title(f"one label per demonstration: {turned.sum()} of {len(psi)} turn (the cubes)", fontsize=9)
fig.tight_layout()
""")
md(r"""
**Exercise 5.** Write `decode_grasp_yaw(h)`: from the head's two numbers $(h_1, h_2)$ (an array of
shape (..., 2), not necessarily of length 1), the grasp yaw in radians, in $(-\pi/4, \pi/4]$.
""")
code(r"""
def decode_grasp_yaw(h):
    "(..., 2) head outputs (about cos 4 psi, sin 4 psi) -> psi in (-pi/4, pi/4], radians."
    ### BEGIN SOLUTION
    h = np.asarray(h, float)
    return np.arctan2(h[..., 1], h[..., 0]) / 4
    ### END SOLUTION
""")
code(r"""
def decode_grasp_yaw_reference(h):
    h = np.asarray(h, float)
    return np.arctan2(h[..., 1], h[..., 0]) / 4

angles = np.radians([0.0, 10.0, -30.0, 44.0, 60.0])     # 60 degrees is -30 for a cube
cases = [(np.stack([np.cos(4 * angles), np.sin(4 * angles)], -1),), (np.array([[2.0, 0.0], [0.0, 0.5]]),)]
done = checks.check(decode_grasp_yaw, decode_grasp_yaw_reference, cases, name="decode_grasp_yaw")
print(np.degrees((decode_grasp_yaw if done else decode_grasp_yaw_reference)(cases[0][0])).round(1))
""")
md(r"""
What the head says on the OOD sample scenes (never trained on), from the shipped laptop DiVA: its
grasp yaw at each demonstration's first step against the label.
""")
code(r"""
from ttlib.policy.training import load_policy

shipped_policy = load_policy(shipped) if shipped.exists() else None
if shipped_policy is not None and shipped_policy.config.grasp_yaw_head:
    ood_eps = episodes.load_folder(episodes.sample_episodes_dir(), ood=True)
    cfg = shipped_policy.config
    ds = PolicyDataset(ood_eps, num_goals=cfg.num_goals, temporal_noise=False, gripper_state=cfg.gripper_state,
                       velocity_state=cfg.velocity_state, action_frame=cfg.action_frame)
    ds.grasp_yaw_labels = True
    items = [ds.item(ds.index.index((e, 0))) for e in range(len(ood_eps))]
    batch = {k: torch.stack([it[k] for it in items]) for k in items[0]}
    with torch.no_grad():
        shipped_policy.forward_batch(batch)
    guess = np.degrees(shipped_policy.predicted_grasp_yaw().numpy())
    truth = np.degrees(decode_grasp_yaw_reference(batch["grasp_yaw"].numpy()))
    display(pd.DataFrame({"prompt": [ep.prompt for ep in ood_eps], "label (deg)": truth.round(1),
                          "head (deg)": guess.round(1)}))
else:
    print("the shipped DiVA has no grasp-yaw head")
""")
md(r"""
What session 14 measured (one run from scratch, `tools/diva_polish_run.py --grasp-yaw-weight 1.0`
on top of session 13's one-phase start-frame recipe: 5,000 steps of 32, 2,751 s on two fp32
threads; the head's squared error fell from 0.82 to 0.004). On 100 held-out validation
demonstrations (`tools/yaw_probe.py --data val_probe`), at each one's first step:

| | grasp yaw, cubes (42) | grasp yaw, the rest (58) | the chunk's own turn to the cube |
|---|---|---|---|
| phase 5 (no head, shipped) | - (never turns) | - | 0.000 rad of the expert's 0.33, correlation 0.00 |
| the head run, step 500 | 23.9 deg mean error (predicting 0: 24.3) | 1.6 deg | 0.032 rad, correlation 0.16 |
| the head run, step 1,750 | 4.1 deg, 86% within 10 deg | 1.3 deg | 0.476 rad, correlation 0.93 |
| the head run, step 5,000 | **1.2 deg, all 42 within 5 deg** | 0.4 deg | 0.558 rad, correlation 0.91 |

So the yaw *is* in a 64 x 96 frame, and a label that every step carries taught the network to read
it between steps 1,000 and 1,500; and once the features held it, the action chunk itself began to
turn, which no loss on the actions alone had achieved. But the run's actions were not yet good
enough to act on: in closed loop it placed 3 of the 100 in-distribution validation scenes with the head's turn (phase 5:
91), and a trace shows why: it grasps, then lifts at a few millimetres a step and stalls. Its
open-loop error on the demonstrations was about four times phase 5's in every translation and five to seven
times in the gripper. 1,500 more steps (lr 2e-4, head weight 0.3) took the loss from 0.285 to 0.227
and the first 15 validation scenes from 0 to 7 placed (phase 5: 13), with the head's turn or the
chunk's alike: still climbing. 2,000 more steps (the same settings) took the loss to 0.153, and
then it placed **94 of 100 validation scenes in distribution and 99 of 100 OOD** (phase 5: 91 / 91),
84 of the 86 cubes among them. It is the shipped DiVA (`policy.scratch` in the laptop profile, three
legs, 4,642 s of fp32 training), and on the test scenes it picks 97 / 97 and places **95 / 95**
(phase 5: 93 / 85): the issue's targets, on both test sets. The lesson is the session's: when a
behaviour is rare in the actions, find the fact behind it that every sample shares, and teach that.
""")
md(r"""
The full measurement is a benchmark:

```
python -m ttlib bench rollouts --methods expert,diva-oracle --episodes 100
```

It prints the paper's Table 3 layout (pick / place, in distribution / OOD), then how each method's
failed episodes failed (the modes above, counted per test set). The ACT baselines
(`act-v`, `act-vl`, `act-vlg`) use the same encoder family without the video plan.
""")
write("solutions/05_diva_tokenlearner.ipynb", C)
