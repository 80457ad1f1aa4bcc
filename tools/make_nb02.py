import sys
sys.path.insert(0, "tools")
from nbbuild import write

C = []
md = lambda s: C.append(("md", s))
code = lambda s: C.append(("code", s))

md(r"""
# 02 · SVD-style video diffusion, and fine-tuning it on language

This&That starts from **Stable Video Diffusion** (SVD), an image-to-video latent diffusion model, and
fine-tunes it in two stages: first with the first frame and the **text** of the instruction
(stage 1, "Language-Conditioned Finetuning" and "UNet Finetuning Details (Stage 1)" in the paper),
then with **gestures** (notebook 03). No SVD weights exist on this machine, so this notebook builds
the same machine small and trains it:

1. a **KL autoencoder** that maps 64 x 96 frames to 4 x 16 x 24 latents, where diffusion works;
2. a **spatio-temporal UNet**: spatial layers with a temporal layer after each, blended by a learned
   factor (SVD's AlphaBlender), cross-attention to a context, added "time ids";
3. the **context**: MiniLM's frozen token states of the prompt and an embedding of the first frame;
4. **stage 0**: a *base* image-to-video model trained without text on generic motion in the
   tabletop world, the stand-in for SVD's internet pretraining;
5. **stage 1**: the base fine-tuned on pick-and-place demonstrations with the text (V+L) and without
   it (V, the paper's vision-only baseline);
6. **sampling** with EDM's Heun solver and classifier-free guidance ramped over the frames;
7. **measuring** the plans: PSNR, SSIM, a Frechet distance over the course's own video features, and
   an **alignment judge** that decides whether a plan does what was asked;
8. asking the prompt directly: does the block that moves change when only the prompt does?
9. a second task that only the prompt can answer: pointing at the named block and at its goal.
10. where SSIM is lost against copying the first frame;
11. the static camera's prior, which wins it back in the decoding.

In the `ci` profile everything trains for a few steps (the pictures show the mechanics, not a good
model); in the `laptop` profile the notebook loads the checkpoints `python -m ttlib reproduce` ships.
""")
code(r"""
import time
import numpy as np
import torch
import matplotlib.pyplot as plt
import pandas as pd
from IPython.display import display

from ttlib import checks, config
from ttlib.data import episodes
from ttlib.vdm.autoencoder import KLAutoencoder, reconstruction_psnr
from ttlib.vdm.clips import ClipDataset, clip_indices, may_flip
from ttlib.vdm.conditioning import VideoConditioner, normalize_context
from ttlib.vdm.model import VideoModel, P_MEAN, P_STD
from ttlib.vdm.sampling import generate
from ttlib.vdm.time_ids import make_time_ids
from ttlib.vdm.training import (episode_frames, load_autoencoder, load_video_model,
                                train_autoencoder_on, train_video_stage)
from ttlib.vdm.unet import count_parameters, describe_shapes
from ttlib.widgets.video import filmstrip

P = config.profile()
V = P.vdm
torch.manual_seed(0)
SHIPPED = config.DATA_SAMPLES / "checkpoints"
def shipped(name):
    path = SHIPPED / name / "checkpoint.pt"
    return path if (P.name != "ci" and path.exists()) else None

demos = episodes.load_folder(episodes.sample_episodes_dir(), ood=False)
ood_demos = episodes.load_folder(episodes.sample_episodes_dir(), ood=True)
print("profile:", P.name, "|", len(demos), "demonstrations,", len(ood_demos), "OOD scenes in the sample")
""")
md(r"""
## 1 · The autoencoder: where the diffusion happens

Diffusion on pixels spends most of its work on detail that does not matter for a plan. A latent
diffusion model first learns an **autoencoder** $x \approx \mathcal{D}(\mathcal{E}(x))$ and diffuses
in its latent space. Ours folds the frame 2 x 2 into channels and halves it once more: 64 x 96 x 3
becomes 16 x 24 x 4 (a 5 cm block keeps about 2 x 2 latent cells). It is a *KL* autoencoder: the
encoder outputs a mean and a variance, training decodes a sample and adds a tiny
$\mathrm{KL}(q(z|x)\,\|\,\mathcal{N}(0, I))$, which keeps the latent space smooth.

The diffusion model assumes unit-variance data ($\sigma_\text{data} = 1$ in SVD's scalings), so
after training we **measure** the latents' standard deviation and store
$\text{scale\_factor} = 1/\mathrm{std}(z)$ with the weights.
""")
code(r"""
path = shipped("vdm_autoencoder")
if path is not None:
    ae = load_autoencoder(path)
    print("loaded", path.relative_to(config.REPO_ROOT))
else:
    ae, ae_res = train_autoencoder_on(demos, steps=V.autoencoder.steps, progress=False)
    ae = ae.eval().requires_grad_(False)
    ae_res.plot(title=f"autoencoder ({P.name}): {V.autoencoder.steps} steps")
held_out = episode_frames(ood_demos, 8)        # frames of scenes the autoencoder never saw
print(f"scale_factor {float(ae.scale_factor):.3f}; held-out PSNR {reconstruction_psnr(ae, held_out):.2f} dB "
      f"(the issue's target at laptop size: >= 32 dB)")
""")
code(r"""
with torch.no_grad():
    x = held_out[:6]
    rec = ((ae.decode(ae.encode(x)) + 1) * 127.5).round().clamp(0, 255).byte()
fig, axes = plt.subplots(2, 6, figsize=(13, 3.2))
for i in range(6):
    axes[0, i].imshow(x[i].permute(1, 2, 0)); axes[1, i].imshow(rec[i].permute(1, 2, 0))
    axes[0, i].axis("off"); axes[1, i].axis("off")
axes[0, 0].set_title("frames", loc="left"); axes[1, 0].set_title("encode -> decode", loc="left");
""")
md(r"""
## 2 · The UNet's anatomy

The input is the noisy latents of $T$ frames with the first frame's latent repeated over the frames
and stacked channel-wise: $4 + 4 = 8$ channels in, 4 out. Inside, the $T$ frames are folded into the
batch. Every spatial residual block is followed by a temporal one (convolutions along the frames),
and the two are blended: $h = \alpha\,h_\text{spatial} + (1 - \alpha)\,h_\text{temporal}$ with a
learned $\alpha = \sigma(m)$. Each transformer block runs spatial self-attention, cross-attention to
the context, and attention over the frames at each position. Attention runs only at the two coarser
levels: at full latent resolution it would dominate a CPU's step.
""")
code(r"""
model = VideoModel.from_profile("VL")
unet = model.denoiser.net.unet
rows = describe_shapes(unet, batch=1, num_frames=V.frames, latent_hw=tuple(V.latent_hw),
                       context_len=model.conditioner.context_len)
display(pd.DataFrame(rows, columns=["part", "output shape"]))
print(f"UNet {count_parameters(unet) / 1e6:.2f} M parameters; "
      f"context encoder {count_parameters(model.conditioner) / 1e6:.2f} M")
""")
md(r"""
## 3 · The context: text tokens and the first frame

This&That gives SVD the CLIP token states of the prompt (77 x 1024) and the CLIP embedding of the first
frame (1 x 1024), concatenated and LayerNorm-ed without learned parameters. We use what exists
offline: MiniLM's frozen token states (24 x 384, cached per prompt) and a small image encoder trained
with the UNet, projected to 1 x 384:

$$c = \mathrm{LN}\big([\,\text{text}_1, \dots, \text{text}_{24};\ \text{img}\,]\big) \in \mathbb{R}^{25 \times 384}.$$

A mask marks the real tokens, so padding is never attended to.

**Exercise 1.** Build the context from the text states, their mask and the image token.
""")
code(r"""
def build_context(text_states, text_mask, image_token):
    '''text_states (B, L, 384), text_mask (B, L) bool, image_token (B, 1, 384)
    -> context (B, L+1, 384) LayerNorm-ed per token, mask (B, L+1) bool (the image token is real).'''
    ### BEGIN SOLUTION
    tokens = torch.cat([text_states, image_token], dim=1)
    mask = torch.cat([text_mask, torch.ones(image_token.shape[0], 1, dtype=torch.bool)], dim=1)
    return torch.nn.functional.layer_norm(tokens, tokens.shape[-1:]), mask
    ### END SOLUTION
""")
code(r"""
cond = model.conditioner
prompts = [demos[0].prompt, demos[1].prompt]
first = torch.stack([torch.as_tensor(d.frames[0]).permute(2, 0, 1) for d in demos[:2]])
with torch.no_grad():
    states, tmask = cond.text_tokens(prompts)
    img = cond.image_token(first)
    expected = cond(first, prompts)
checks.check(build_context, lambda s, m, i: expected, [(states, tmask, img)], name="build_context")
print(prompts[0], "->", int(tmask[0].sum()), "real text tokens of", tmask.shape[1])
""")
md(r"""
## 4 · The added time ids

Besides the noise level, SVD is told three numbers: the frame rate, a **motion bucket id** (how much
should move) and the strength of the noise added to the conditioning frame. Each is embedded
sinusoidally, passed through an MLP and added to the time embedding. This&That fixes the motion
bucket at 200 and the conditioning noise at 0.1 in training and inference; so does the course. The
conditioning frame gets that noise before it is encoded, so the model cannot copy its fine pixels.
""")
code(r"""
ids = make_time_ids(2, fps=V.fps, motion_bucket_id=V.motion_bucket_id, noise_aug_strength=V.noise_aug_strength)
print("time ids [fps, motion bucket, noise aug]:", ids[0].tolist())
with torch.no_grad():
    emb = unet.time_embed(torch.tensor([0.0, 1.0]), ids)
print("time embedding", tuple(emb.shape), "(one row per clip, added in every residual block)")
""")
md(r"""
## 5 · Training: SVD's variant of EDM, stage 0 then stage 1

In notebook 01's terms, SVD uses **v-scalings** (which fix $\sigma_\text{data} = 1$, hence the
measured scale factor), $c_\text{noise} = \tfrac14 \ln\sigma$, and log-normal training noise with
SVD_Xtend's $P_\text{mean} = 0.7$, $P_\text{std} = 1.6$: a video is redundant across frames, so more of
training goes to high noise, where *what moves where* is decided. The loss is
$\mathbb{E}\,\lambda(\sigma)\,\lVert D(z + \sigma n; \sigma, c) - z\rVert^2$ with $\lambda = 1/c_\text{out}^2$.

**Clips.** Each episode is subsampled uniformly to $T$ frames (first and last always in), with a little
jitter of the inner frames; clips are flipped left-right with probability 0.45, except when the prompt
says *left* or *right* (a mirror would make it false). **Conditioning dropout** (one draw $r$ per clip):
the context is zeroed when $r < 0.2$, the first-frame latent when $0.1 \le r < 0.3$; that is what
guidance's unconditional branch sees at sampling time.

**What is diffused.** SVD diffuses the latents $z_{1..T}$ themselves and must re-draw the whole scene
in every frame. An alternative is the *residual* $r_t = z_t - z_0$, with $z_0$ added back after
sampling: where nothing moves the target is exactly zero (below), so the static scene is kept by
construction (`VideoModel(target="residual")`; its std on the demonstrations' clips is 0.95, so
$\sigma_\text{data} = 1$ still holds). The course measured both: residual stage 0, V and V+L
(600 + 3,000 steps) fell short of the latent models (600 + 6,000) on PSNR, SSIM, the Frechet distance
and alignment (`results/vdm_residual.json`), so the shipped models diffuse latents, as SVD does. What
limits them is the moving arm and block, not the static scene.

**Stage 0** learns motion in this world without text, from generic motion episodes: random arm moves,
pushes, drops (recorded below, a few in `ci`). **Stage 1** starts from stage 0's weights and learns from
the demonstrations, with the prompt (V+L) or without (V).
""")
code(r"""
print("clip of a 77-frame episode:", clip_indices(77, V.frames).tolist())
for p in [demos[0].prompt, "put the red cube to the left of the grey cylinder"]:
    print(f"may flip {may_flip(p)!s:5}  {p}")
""")
code(r"""
# The residual of one demonstration clip: zero in frame 0, non-zero only where the arm moves.
clips = ClipDataset(demos[:1], ae, num_frames=V.frames, flip_p=0.0, progress=False)
z = clips.clip(0, jitter=False)["latents"][None]                      # (1, T, 4, h, w)
r = z - z[:, :1]                     # what VideoModel(target="residual").to_target(z) diffuses
assert torch.equal(r[0, 0], torch.zeros_like(r[0, 0]))
fig, axes = plt.subplots(1, V.frames, figsize=(1.6 * V.frames, 1.4))
for t, ax in enumerate(axes):
    ax.imshow(r[0, t].abs().amax(0), vmin=0, vmax=2, cmap="magma"); ax.set_axis_off(); ax.set_title(f"|r_{t}|", fontsize=8)
plt.suptitle("the residual r_t = z_t - z_0 of one clip: zero wherever nothing moves", fontsize=9);
""")
code(r"""
from ttlib.sim.motion import run_motion_episode
from ttlib.sim.world import World

path0 = shipped("vdm_stage0")
if path0 is not None:
    stage0 = load_video_model(path0)
    res0_losses = torch.load(path0, weights_only=False)["losses"]
else:
    world = World(image_hw=P.sim.image_hw)
    motion = [run_motion_episode(world, 500_000 + i)[0] for i in range(4)]
    world.close()
    filmstrip(motion[0].frames, n=8, titles=None)
    res0 = train_video_stage("stage0", motion, ae, steps=V.stage0.steps, progress=False)
    stage0, res0_losses = res0.model.eval(), res0.losses
""")
code(r"""
def stage1(mode):
    path = shipped(f"vdm_{mode}")
    if path is not None:
        return load_video_model(path), torch.load(path, weights_only=False)["losses"]
    # start from stage 0: the shipped checkpoint, or the model trained above
    res = train_video_stage("stage1", demos, ae, mode=mode, init=path0 or stage0, steps=V.stage1.steps, progress=False)
    return res.model.eval(), res.losses

vl_model, vl_losses = stage1("VL")
v_model, v_losses = stage1("V")
fig, ax = plt.subplots(figsize=(7, 3))
for name, l in [("stage 0 (motion, no text)", res0_losses), ("stage 1 V", v_losses), ("stage 1 V+L", vl_losses)]:
    l = np.asarray(l); k = max(1, len(l) // 20)
    ax.plot(np.convolve(l, np.ones(k) / k, mode="valid"), label=name)
ax.set_yscale("log"); ax.set_xlabel("step"); ax.set_ylabel("loss"); ax.legend();
""")
md(r"""
## 6 · Sampling with a guidance ramp

A plan is sampled with EDM's Heun solver from $\sigma_\max$ to 0. Every evaluation is **guided**:
$D = D_\text{uncond} + w\,(D_\text{cond} - D_\text{uncond})$, where the unconditional branch gets the
null context and a zero first-frame latent. SVD ramps $w$ over the frames, from 1 at the first (which is
given) to 3 at the last (which is furthest from it and needs the condition most).

**Exercise 2.** Write the ramp: one scale per frame, linear from `lo` to `hi`.
""")
code(r"""
def my_guidance_ramp(num_frames, lo=1.0, hi=3.0):
    ### BEGIN SOLUTION
    return torch.linspace(lo, hi, num_frames)
    ### END SOLUTION
""")
code(r"""
from ttlib.diffusion.guidance import guidance_ramp
checks.check(my_guidance_ramp, guidance_ramp, [(8, 1.0, 3.0), (14, 1.0, 3.0), (2, 0.5, 2.0)], name="my_guidance_ramp")
""")
code(r"""
ep = demos[2]
steps = V.sampler.steps
t0 = time.perf_counter()
plan_vl = generate(ep.frames[0], ep.prompt, steps=steps, seed=0, model=vl_model, autoencoder=ae)
print(f"one V+L plan: {time.perf_counter() - t0:.1f} s ({steps} Heun steps, guidance)")
plan_0 = generate(ep.frames[0], None, steps=steps, seed=0, model=stage0, autoencoder=ae)
truth = np.asarray(ep.frames)[clip_indices(len(ep), V.frames).numpy()]
print("prompt:", ep.prompt)
filmstrip(truth, n=V.frames); plt.suptitle("ground truth")
filmstrip(plan_0, n=V.frames); plt.suptitle("stage 0 (no text)")
filmstrip(plan_vl, n=V.frames); plt.suptitle("stage 1, V+L");
""")
md(r"""
**Measured: does stochastic sampling help?** EDM's Algorithm 2 ("churn") adds fresh noise before each
step in its window $\sigma \in [0.05, 50]$, raising $\sigma$ by $\gamma = \min(S_\text{churn}/N, \sqrt2 - 1)$;
on notebook 01's toy it helped. Here it does not (`generate(..., churn=S)`, `tools/plan_quality.py
--churn 0,2,5,10`, 24 validation scenes, results/plan_quality_val24_churn_session26.txt), all frames:

| $S_\text{churn}$ | PSNR | SSIM | aligned |
|---|---|---|---|
| 0 (deterministic Heun, the default) | 20.67 | 0.813 | **21 / 24** |
| 2 | 20.84 | 0.814 | 19 / 24 |
| 5 | 20.72 | 0.811 | 19 / 24 |
| 10 | 20.57 | 0.808 | 20 / 24 |

The fresh noise costs a plan or two its alignment for no clear gain in SSIM, so the default stays
deterministic.
""")
md(r"""
## 7 · Measuring the plans

**PSNR and SSIM** against the ground-truth clip say how close a plan is to what the expert did.
**TTFD** is the course's Frechet distance: Gaussians fitted to features of real and imagined videos,
features from a small video network the course trains itself (so it is *not* FVD, and its numbers
compare models within the course only).

The **alignment judge** stands in for the paper's user study. From the plan and the intended task it
tracks the blocks by colour in the first and last frames: the intended block must have left its start
and arrived at the goal, and every other block must have stayed. It is validated before it is trusted:
ground-truth videos must be judged aligned (>= 0.98), videos paired with another episode's intent must
not (<= 0.05).
""")
code(r"""
from ttlib.eval.alignment import intent_of, judge
from ttlib.eval.video import compare_videos

j = judge(truth, intent_of(ep))
print("ground truth:", j.aligned, "-", j.reason)
for name, plan in [("stage 0", plan_0), ("V+L", plan_vl)]:
    m = compare_videos(torch.as_tensor(plan).permute(0, 3, 1, 2)[None], torch.as_tensor(truth).permute(0, 3, 1, 2)[None])
    jj = judge(plan, intent_of(ep))
    print(f"{name:8} PSNR {m['psnr_db']:.2f} dB  SSIM {m['ssim']:.3f}  aligned {jj.aligned} ({jj.reason})")
""")
md(r"""
## 8 · Does the plan follow the prompt?

A plan can score well on PSNR and still ignore its prompt: the arm moves *some* block the way the demos
do. To ask the prompt directly, hold everything else fixed. From one first frame and one noise seed,
make one plan per block, each prompt naming that block ("put the <block i> in front of the
<block i+1>"). The judge's colour masks give every block's share still at its start in each plan's last
frame; stacked, they form the **kept matrix** $K_{ib}$ (row $i$: the prompt names block $i$). A model
that reads its prompt has a low diagonal. Two summaries:

$$\text{hit rate} = \tfrac1n \textstyle\sum_i [\arg\min_b K_{ib} = i], \qquad
\text{contrast} = \tfrac1n \sum_b \Big(K_{bb} - \tfrac{1}{n-1}\sum_{i \ne b} K_{ib}\Big).$$

The hit rate's chance level is $1/n$. The contrast compares each block with itself, so a block that
moves whatever the prompt says (say, the one nearest the arm) adds nothing: below 0, naming a block
makes it move.
""")
code(r"""
from ttlib.eval.grounding import grounding_prompts, grounding_summary, kept_shares
from ttlib.sim.camera import Camera
from ttlib.sim.scene import Scene

scene, camera = Scene.from_dict(ep.scene), Camera.from_dict(ep.camera)
rows, lasts = [], []
for task, prompt in grounding_prompts(scene, camera):
    plan = generate(ep.frames[0], prompt, steps=steps, seed=0, model=vl_model, autoencoder=ae)
    rows.append(kept_shares(plan, scene, task, camera)); lasts.append((prompt, plan[-1]))
kept = np.stack(rows)
fig, axes = plt.subplots(1, len(lasts) + 1, figsize=(3.2 * (len(lasts) + 1), 2.4))
for ax, (prompt, last) in zip(axes, lasts):
    ax.imshow(last); ax.set_axis_off(); ax.set_title(prompt.replace(" in front of", "\nin front of"), fontsize=7)
axes[-1].imshow(kept, vmin=0, vmax=1, cmap="viridis"); axes[-1].set_xlabel("block"); axes[-1].set_ylabel("prompt names block")
axes[-1].set_title("kept matrix K", fontsize=8)
print(grounding_summary(kept))
""")
md(r"""
**Exercise 3.** Write the contrast from the kept matrix (the equation above).
""")
code(r"""
def my_contrast(kept):
    ### BEGIN SOLUTION
    k = np.asarray(kept, dtype=float)
    n = len(k)
    others = (k.sum(axis=0) - np.diag(k)) / (n - 1)
    return float(np.mean(np.diag(k) - others))
    ### END SOLUTION
""")
code(r"""
rng = np.random.default_rng(0)
checks.check(my_contrast, lambda k: grounding_summary(k)["contrast"],
             [kept, rng.uniform(size=(4, 4)), np.eye(3), np.ones((2, 2))], name="my_contrast")
""")
md(r"""
What the course measured on the laptop V+L shipped before session 15 (`tools/prompt_grounding.py`,
8 test scenes, 32 plans): the block that moves most is the named one in 0.22 of the plans, against
chance 0.25 (section 9 shows what changed it). The
denoiser does read the prompt (`tools/prompt_loss_gap.py`: the loss with another block's prompt is 4 to
10 % higher than with the right one, at every noise level), but not enough to choose the block:
`tools/x0_grounding.py` judges the denoiser's own guess of the clean video at each Heun step, and the
block that moves is already fixed, without the prompt, in its first guess at $\sigma = 80$. This is the
main reason those V+L plans were rarely aligned. This&That starts from SVD, pretrained
on millions of videos, and fine-tunes it for thousands of GPU steps; the course's model learns the
binding of colour words to places in the first frame from 400 demonstrations on two CPU cores.
**Exercise 4 (open).** Each training first frame comes with one prompt, so a model can lower its loss by
guessing which block moves from the scene alone. `python -m ttlib data record --kind second_task` records
a second task on the same scenes; how would you change training so that the prompt is the only way to
tell the two clips apart, and how would you check with the kept matrix that it worked?
""")
md(r"""
## 9 · A second task: point at the named block

Why does the prompt not choose the block? In a clip the moved block is one or two latent cells of
16 x 24, so the diffusion loss pays little for moving the wrong one, and the model learns the scene's
favourite block instead. Notebook 05's DiVA had the same kind of gap (the turn to a cube's yaw) and
closed it with a head that predicts, from the shared features, the one fact every sample of a
demonstration carries. Here that fact is the task's two points, known from the simulator: where the
named block starts, and where it must end (the alignment judge's `intent_of`).

The **locator** is a 1 x 1 convolution on the UNet's last full-resolution features: two maps of
logits over the latent cells, read on the clip's first frame (the pick) and on its last (the goal).
Its loss is the cross-entropy against a small Gaussian $q$ around the true cell $c^*$,

$$q(c) \propto \exp\!\Big(-\frac{\lVert c - c^*\rVert^2}{2 \cdot 0.75^2}\Big), \qquad
\mathcal{L}_\text{locate} = -\sum_c q(c)\,\log \operatorname{softmax}(\ell)_c,$$

added to the diffusion loss with a weight $\lambda$ (`video_loss(locator_weight=)`). At high noise
the noisy frames say nothing, so only the prompt and the first frame can answer: the features the
denoiser shares with the head must then hold which block the words name. Clips whose conditioning
was dropped are left out (without words there is no answer). The pixel of a point maps to the cell
$\big((y + \tfrac12)/4 - \tfrac12,\ (x + \tfrac12)/4 - \tfrac12\big)$ of the 4x-smaller latent.
""")
code(r"""
from ttlib.vdm.clips import task_points
from ttlib.vdm.locator import pixel_to_cell, predicted_cells, target_maps

pts = task_points(ep)                                   # (2, 2): pick and goal, (x, y) pixels
q = target_maps(pts[None], ep.frames[0].shape[:2], tuple(V.latent_hw))[0].reshape(2, *V.latent_hw)
fig, axes = plt.subplots(1, 3, figsize=(10, 2.4))
axes[0].imshow(ep.frames[0]); axes[0].plot(*pts[0], "w+", ms=12, mew=2); axes[0].plot(*pts[1], "wx", ms=10, mew=2)
axes[0].set_title(ep.prompt, fontsize=7)
for ax, m, name in zip(axes[1:], q, ["pick target q", "goal target q"]):
    ax.imshow(m, cmap="magma"); ax.set_title(name, fontsize=8)
for ax in axes: ax.set_axis_off()
""")
md(r"""
**Exercise 6.** Write the soft target of one point: the Gaussian over the latent cells around the
point's cell, normalised to sum 1 (flattened row by row, as `target_maps` returns it).
""")
code(r"""
def my_target(px, image_hw, latent_hw, sigma=0.75):
    ### BEGIN SOLUTION
    r0, c0 = pixel_to_cell(px, image_hw, latent_hw)
    r = torch.arange(latent_hw[0], dtype=torch.float32)[:, None]
    c = torch.arange(latent_hw[1], dtype=torch.float32)[None, :]
    g = torch.exp(-((r - r0) ** 2 + (c - c0) ** 2) / (2 * sigma ** 2)).flatten()
    return g / g.sum()
    ### END SOLUTION
""")
code(r"""
def ref_target(px, image_hw, latent_hw):
    both = torch.tensor([[list(px), list(px)]], dtype=torch.float32)
    return target_maps(both, image_hw, latent_hw)[0, 0]

checks.check(my_target, ref_target, [((10.0, 20.0), (64, 96), (16, 24)), (tuple(pts[1].tolist()), (64, 96), (16, 24)),
                                     ((0.0, 0.0), (32, 48), (8, 12))], name="my_target")
""")
md(r"""
The head on a V+L model. In the `laptop` profile the shipped V+L carries a trained locator; in `ci` a
tiny one is trained here for a few steps (its maps show the mechanics, not a trained head). From the
same first frame at $\sigma = 80$, where the noisy frames hold nothing, the pick map for the
recorded prompt and for a prompt that names another block:
""")
code(r"""
loc_model = vl_model
if loc_model.denoiser.net.unet.locator is None:
    res_loc = train_video_stage("stage1", demos, ae, mode="VL", init=vl_model, steps=V.stage1.steps, progress=False,
                                unet={"locator": True}, settings={"locator_weight": 0.1})
    loc_model = res_loc.model.eval()
    print("trained a locator for", V.stage1.steps, "steps; its loss:", [round(x, 2) for x in res_loc.metrics["locator_loss"][::5]])

def pick_map(prompt, sigma=80.0, seed=0):
    clip = ClipDataset([ep], ae, num_frames=V.frames, flip_p=0.0, progress=False).clip(0, jitter=False)
    g = torch.Generator().manual_seed(seed)
    x = clip["latents"][None] + sigma * torch.randn(clip["latents"][None].shape, generator=g)
    first = clip["frames"][:1]
    with torch.no_grad():
        context, mask = loc_model.context(first, [prompt])
        loc_model.denoise(x, torch.tensor([sigma]), ae.encode(first), context, mask)
    logits = loc_model.denoiser.net.unet.last_locator
    return logits[0, 0].softmax(-1).reshape(*V.latent_hw)

def overlay(ax, frame, cell_map, cmap="magma", alpha=0.6):
    # a map over the latent cells drawn on its frame: each cell covers its 4 x 4 pixels
    ax.imshow(frame); ax.set_axis_off()
    ax.imshow(np.asarray(cell_map), cmap=cmap, alpha=alpha,
              extent=(-0.5, frame.shape[1] - 0.5, frame.shape[0] - 0.5, -0.5))

other = [p for _, p in grounding_prompts(scene, camera) if p != ep.prompt][0]
fig, axes = plt.subplots(1, 2, figsize=(7, 2.4))
for ax, prompt in zip(axes, [ep.prompt, other]):
    overlay(ax, ep.frames[0], pick_map(prompt).numpy())
    ax.set_title(prompt.replace(" in front of", "\nin front of"), fontsize=7)
""")
md(r"""
What the course measured (sessions 15-16, laptop profile). The shipped V+L of the earlier sessions went on
from its 6,600 steps with the locator, on the demonstrations and a **second task on each of their
scenes** (`python -m ttlib data record --kind second_task`: the same first frame with another prompt,
so that only the words tell the two clips apart), batch 4 + 2 locator clips, lr $10^{-4}$, EMA 0.999.
`python tools/locator_probe.py CKPT` asks the head, on 32 held-out demonstrations at $\sigma = 80$,
whether the block nearest its pick cell is the named one (chance 0.25); `python
tools/prompt_grounding.py --vl CKPT` asks the *plans* (8 test scenes x 4 prompts, as in section 8):

| model | head: named block at $\sigma$ 80 | head: goal within 1.5 cells | plans: named block moved most | contrast |
|---|---|---|---|---|
| shipped before (no head) | - | - | 0.22 | +0.014 |
| head trained on SVD's training sigmas (1,250 steps) | 0.16 | 0.28 | not measured | |
| + 2,500 steps, locator clips at $\sigma$ 20-80 | 0.78 | 0.66 | 0.38 | -0.172 |
| + 2,000 steps, those clips in the diffusion loss too | 0.97 | 0.69 | 0.53 | -0.372 |
| the same, guidance dropping the context only | | | 0.66 | -0.491 |
| + 2,000 more steps as the last | 0.97 | 0.75 | 0.62 | -0.441 |
| + 2,000 more (session 16) | 0.97 | 0.59 | **0.72** | -0.536 |
| + 2,000 more | 0.97 | 0.66 | 0.69 | -0.514 |
| + 2,000 more (shipped in session 16) | **0.97** | 0.72 | 0.69 | -0.519 |

Three lessons. A head trained where the noisy frames still show the answer learns to read the frames
(the first row): it must be asked where only the prompt can answer. Once the features hold the named
block, the plans start to follow the prompt, and more so when the denoiser trains more at the noise
levels where the block is chosen (the second leg). And knowing *which* block is not yet *carrying it
to the goal*: the alignment table below counts a plan only if the block arrives whole and the others
stay, and that is where the plans still fail most.
""")
md(r"""
### The track: where the named block is in every frame

The two points say *which* block and *where it ends*; nothing yet says *how it gets there*. The plans
above show it: the block leaves its start and fades on the way instead of riding in the gripper. The
simulator knows the answer for every frame of a demonstration: the picked block's centre, projected
with the camera (`ttlib.vdm.clips.block_track`). The **track** asks the locator's pick map of every
frame $t$ of the clip for the block's cell $c^*_t$ in that frame, with the same soft target,

$$\mathcal{L}_\text{track} = -\frac{1}{T}\sum_{t=0}^{T-1}\sum_c q_t(c)\,\log \operatorname{softmax}(\ell_t)_c,$$

on the same high-noise clips (`video_loss(track_weight=)`). It adds no weights: frame 0's map is the
pick map, and frames 1..T-1 use the same head. At $\sigma = 80$ the features must then hold the
whole path of the named block, frame by frame: the plan the denoiser has to draw.
""")
code(r"""
from ttlib.vdm.clips import block_track
from ttlib.vdm.locator import point_maps

idx = clip_indices(len(ep), V.frames)
track = block_track(ep)[idx]                                   # (T, 2): the named block's pixel per frame
qt = point_maps(track[None], ep.frames[0].shape[:2], tuple(V.latent_hw))[0].reshape(-1, *V.latent_hw)
shown = [0, V.frames // 3, 2 * V.frames // 3, V.frames - 1]

def show_on_clip(maps, title, cmap="magma"):
    # maps (T, h, w) over the clip's latent cells, drawn on four of its frames
    fig, axes = plt.subplots(1, len(shown), figsize=(10, 2.0))
    for ax, t in zip(axes, shown):
        overlay(ax, np.asarray(ep.frames)[int(idx[t])], maps[t].numpy(), cmap, alpha=0.5)
        ax.set_title(title(t), fontsize=8)

show_on_clip(qt, lambda t: f"frame {t}: target $q_{{{t}}}$")
print("the named block's path in pixels (x, y):", [tuple(round(v) for v in p) for p in track.tolist()])
""")
md(r"""
**Exercise 7.** The track's targets must follow the frames when a clip is flipped left-right (section
4). Write the flipped track: a frame of width $W$ maps pixel $x$ to $W - 1 - x$ and keeps $y$. The
check compares yours with `flip_points` on the track above, on the task's two points and on a tiny
frame.
""")
code(r"""
from ttlib.vdm.locator import flip_points

def my_flipped_track(track, width):
    ### BEGIN SOLUTION
    out = track.clone()
    out[:, 0] = width - 1 - out[:, 0]
    return out
    ### END SOLUTION
""")
code(r"""
def ref_flipped_track(track, width):
    return flip_points(track[None], torch.tensor([True]), width)[0]

W = ep.frames[0].shape[1]
checks.check(my_flipped_track, ref_flipped_track, [(track, W), (task_points(ep), W), (torch.tensor([[0.0, 5.0]]), 48)],
             name="my_flipped_track")
""")
md(r"""
What the course measured (session 16, laptop profile). Both runs start from the shipped V+L of
session 15 and train 2,000 more steps with the locator's recipe above; the second adds the track with
weight 0.5. `tools/locator_probe.py` now also says how often the pick map on frames 1..T-1 lands
within 1.5 cells of the named block; `tools/plan_quality.py --episodes 16` judges plans on 16 test
scenes:

| run (+ 2,000 steps) | head: track at $\sigma$ 80 | head: goal | plans: named block moved most | contrast | plans aligned (16) | PSNR | SSIM |
|---|---|---|---|---|---|---|---|
| start (session 15's shipped V+L) | 0.36 | 0.75 | 0.62 | -0.441 | 0.12 | 18.41 | 0.735 |
| the same recipe | 0.32 | 0.59 | **0.72** | -0.536 | **0.19** | 18.60 | 0.740 |
| the same with the track | **0.75** | 0.75 | 0.69 | -0.455 | 0.06 | 18.55 | 0.739 |

The head learned the path: at $\sigma = 80$ it finds the named block in three of four later frames,
against one in three before. The plans did not follow it. A feature that *knows* where the block
will be is not yet a denoiser that *draws* it there: what the diffusion loss pays for is still a
block of 1-2 latent cells, and at high noise its best guess stays a blur of the places the block
might be. The course keeps the track as a measured negative result and ships the run without it.
""")
md(r"""
### Weighting the loss on the named block

The judge's most broken rule in the plans above is *no new blob of the picked colour*: the plan
chooses the block and then draws it faintly, or not at all, at its goal. The diffusion loss is a mean
over the 16 x 24 latent cells of every frame, and the named block fills about 2 x 2 of them, so a
plan that loses the block on the way costs the loss almost nothing. The **motion weights**
(`ttlib.vdm.model.motion_weights`, $w_t(c) \propto 1 + s\,\lvert z_t(c) - z_0(c)\rvert$, the mean
over the latent channels) put more weight where a clip changes from its first frame, but the arm
changes a fifth of the frame. The **block weights** use the track instead: in frame $t$ each cell $c$ gets

$$w_t(c) \propto 1 + s\,\max\big(b(c; c^*_t),\ b(c; c^*_0)\big), \qquad
b(c; c^*) = \exp\!\Big(-\frac{\lVert c - c^*\rVert^2}{2 \cdot 1^2}\Big),$$

where the block is now and where it started (the hole it must leave), scaled to mean 1 over the clip
so that the loss keeps its size (`video_loss(block_weight=)`; with the motion weights too, their
product, scaled again).
""")
code(r"""
from ttlib.vdm.model import block_weights

bw = block_weights(track[None], ep.frames[0].shape[:2], tuple(V.latent_hw), 8.0)[0, :, 0]   # (T, h, w)
show_on_clip(bw, lambda t: f"frame {t}: weights, max {float(bw[t].max()):.1f}", cmap="viridis")
print(f"share of the loss on the 2 x 2 cells around the block in the last frame: "
      f"{float(bw[-1].flatten().topk(4).values.sum() / bw[-1].sum()):.3f} (all alike: {4 / bw[-1].numel():.3f})")
""")
md(r"""
**Exercise 8.** Write the block weights of one clip: `track` is (T, 2) pixels, the result (T, h, w)
with the mean over all of it equal to 1. Use `pixel_to_cell` (or its batched form
`ttlib.vdm.locator.pixels_to_cells`) for the cells.
""")
code(r"""
def my_block_weights(track, image_hw, latent_hw, strength):
    ### BEGIN SOLUTION
    from ttlib.vdm.locator import pixels_to_cells
    rows, cols = pixels_to_cells(track.float(), image_hw, latent_hw)          # (T,) each
    r = torch.arange(latent_hw[0], dtype=torch.float32)[None, :, None]
    c = torch.arange(latent_hw[1], dtype=torch.float32)[None, None, :]
    here = torch.exp(-0.5 * ((r - rows[:, None, None]) ** 2 + (c - cols[:, None, None]) ** 2))
    start = torch.exp(-0.5 * ((r - rows[0]) ** 2 + (c - cols[0]) ** 2)).expand_as(here)
    w = 1.0 + strength * torch.maximum(here, start)
    return w / w.mean()
    ### END SOLUTION
""")
code(r"""
def ref_block_weights(track, image_hw, latent_hw, strength):
    return block_weights(track[None], image_hw, latent_hw, strength)[0, :, 0]

checks.check(my_block_weights, ref_block_weights,
             [(track, (64, 96), (16, 24), 8.0), (track, (64, 96), (16, 24), 0.0),
              (torch.tensor([[3.0, 4.0], [20.0, 10.0]]), (32, 48), (8, 12), 2.0)], name="my_block_weights")
""")
md(r"""
What the course measured (session 17, laptop profile). Session 16's last leg added the motion
weights (`--motion-weight 4`) to the locator's recipe; both runs below go on 2,000 steps from it,
the second with the block weights on every block of the scene (`--block-weight 8
--block-weight-all`: the named block's path and the others' places, which must stay). The same
16 test scenes and tools as above; the last two columns count the judge's two most broken rules:

| run (+ 2,000 steps) | plans: named block moved most | contrast | plans aligned (16) | PSNR | SSIM | no new blob | another block left |
|---|---|---|---|---|---|---|---|
| start (motion weights from the shipped leg 6) | 0.72 | -0.574 | 0.31 | 18.57 | 0.737 | 6 | 6 |
| motion weights | **0.81** | -0.623 | 0.38 | 18.61 | 0.738 | 5 | 6 |
| motion + block weights | 0.75 | -0.599 | **0.50** | 18.60 | 0.738 | **3** | 6 |
| + 2,000 more, block weights twice as strong (shipped in session 17) | 0.78 | **-0.637** | **0.50** | **18.71** | **0.741** | **3** | **5** |

The block weights did what they were for: fewer plans lose the block on the way (3 against 5), and
half the plans are now aligned, with PSNR and SSIM unchanged. They did little to stop the plans from
disturbing another block, although those cells are weighted too. With the ramp of guidance to 2
instead of 3 this model aligned on 0.56 of the same scenes (PSNR 18.67); the course keeps
SVD-style guidance 1 to 3 as its default, and higher guidance aligned less (session 16's last leg:
0.38, 0.31, 0.25 and 0.19 for ramps to 2, 3, 2-4 and 5; `results/plan_quality_*_guidance.txt`).
""")
md(r"""
### Weighting the last frames

A plan is for where it ends: the named block on its goal, the others where they were. Every rule the
judge found broken in session 17's plans is about the **last frame** (another block gone from its start,
the block off its goal or never drawn there), while frame 0 is given (its latent is the condition) and
the middle frames are mostly the arm on its way. The **end weights** tilt the loss along the clip:

$$w_t \propto 1 + s\,\frac{t}{T - 1}, \qquad t = 0, \dots, T - 1,$$

scaled to mean 1 over the frames, so the last frame weighs $1 + s$ times the first and the loss keeps
its size (`video_loss(end_weight=)`; with the motion and block weights, the product, scaled again).
""")
code(r"""
from ttlib.vdm.model import end_weights

fig, ax = plt.subplots(figsize=(6, 2.4))
for k, s_end in enumerate((0.0, 3.0, 6.0)):
    w_end = end_weights(torch.zeros(1, V.frames, 1, 1, 1), s_end)[0, :, 0, 0, 0]
    ax.bar(np.arange(V.frames) + 0.27 * (k - 1), w_end.numpy(), width=0.27, label=f"s = {s_end:g}")
ax.set_xlabel("frame t"); ax.set_ylabel("weight"); ax.legend(fontsize=8)
ax.set_title("end weights: mean 1 over the clip", fontsize=9);
""")
md(r"""
**Exercise 9.** Write the end weights of a clip of `T` frames: a (T,) tensor, linear in t from
1 to 1 + `strength`, then divided by its mean.
""")
code(r"""
def my_end_weights(T, strength):
    ### BEGIN SOLUTION
    ramp = torch.linspace(0.0, 1.0, T)          # T = 1 gives [0.]: one weight, 1
    w = 1.0 + strength * ramp
    return w / w.mean()
    ### END SOLUTION
""")
code(r"""
def ref_end_weights(T, strength):
    return end_weights(torch.zeros(1, T, 1, 1, 1), strength)[0, :, 0, 0, 0]

checks.check(my_end_weights, ref_end_weights, [(8, 3.0), (8, 0.0), (14, 6.0), (1, 2.0)],
             name="my_end_weights")
""")
md(r"""
What the course measured (session 18, laptop profile; the same tools and 16 test scenes as above),
each run 2,000 steps with session 17's motion and block weights (4; 16, every block) plus the end weights:

| run (+ 2,000 steps) | plans: named block moved most | contrast | plans aligned (16) | PSNR | SSIM | another block left | far from the goal | picked block still at its start | no new blob |
|---|---|---|---|---|---|---|---|---|---|
| start (session 17's shipped model) | 0.78 | **-0.637** | 0.50 | 18.71 | 0.741 | **5** | 5 | **2** | 3 |
| end weights, s = 3 | 0.78 | -0.628 | **0.56** | 18.72 | 0.737 | 6 | 5 | 3 | 2 |
| end weights, s = 6 (shipped in session 18) | 0.78 | -0.596 | **0.56** | **18.76** | **0.743** | 6 | 5 | 3 | **1** |

One more scene of 16 aligned, and the best PSNR and SSIM the course has measured, but a small step:
the plans that pick the wrong block (the picked one still at its start, another gone from its place:
3 of 16) and those that carry the block somewhere else (19-57 px from a goal they must reach within
4-6 px) did not change. Both are about *which* block and *where*, and weighting the last frame more
does not tell the model that; the plans that lost the block on the way (no new blob) fell again,
3 -> 2 -> 1. Read each scene's verdict in `results/plan_quality_end12.txt`
(`python tools/plan_quality.py --vl CKPT --episodes 16 --split test`).

A caution about every table of this section: sessions 15-18 chose their legs on these 16 test
scenes, the same ones `bench vdm` reports, so its in-distribution alignment is no longer a clean
held-out figure (its OOD scenes were never used to choose). A course that picks models should pick
them on validation scenes; since session 18 the tools read validation seeds by default. Keep that in
mind when you compare a 0.50 with a 0.56: on 16 scenes that is one scene.
""")
md(r"""
### How sure is a rate on a few scenes?

Session 19 measured the shipped model of session 18 on scenes that no one had chosen on: it aligned
on **12 of 32 validation scenes** (0.38) and on 2 of 16 other unseen in-distribution scenes (seeds
0-15, the shipped sample scenes: 0.12), against 9 of the 16 test scenes the legs had been picked on
(0.56). That is the *winner's curse*: pick the best of several noisy measurements on the same scenes
and the pick looks better than it is, on those scenes. The honest figure comes from scenes the choice
never saw, and it needs its error bar. For k aligned plans of n, with $\hat p = k/n$, the Wilson
score interval at $z = 1.96$ (95 %) is

$$\frac{\hat p + \frac{z^2}{2n}}{1 + \frac{z^2}{n}} \;\pm\; \frac{z}{1 + \frac{z^2}{n}}
\sqrt{\frac{\hat p(1-\hat p)}{n} + \frac{z^2}{4n^2}},$$

which, unlike $\hat p \pm z\sqrt{\hat p(1-\hat p)/n}$, stays inside [0, 1] and is not empty at
k = 0 (`ttlib.eval.rates.wilson_interval`).
""")
code(r"""
from ttlib.eval.rates import wilson_interval

measured = {"16 test scenes (chosen on)": (9, 16), "32 validation scenes": (12, 32),
            "16 other unseen scenes": (2, 16)}
fig, ax = plt.subplots(figsize=(6, 2.2))
for i, (k, n) in enumerate(measured.values()):
    lo, hi = wilson_interval(k, n)
    ax.errorbar(k / n, i, xerr=[[k / n - lo], [hi - k / n]], fmt="o", capsize=4)
    ax.text(hi + 0.02, i, f"{k}/{n}", va="center", fontsize=8)
ax.axvline(0.80, color="k", ls="--", lw=1, label="target 0.80")
ax.set_yticks(range(len(measured))); ax.set_yticklabels(list(measured), fontsize=8)
ax.set_xlim(0, 1); ax.set_xlabel("plans aligned with the intent (95 % Wilson interval)")
ax.legend(fontsize=8, loc="upper right"); ax.set_title("session 18's shipped V+L", fontsize=9);
""")
md(r"""
**Exercise 10.** Write the Wilson interval `(low, high)` of `k` successes in `n` trials from the
equation above, clipped to [0, 1]. The cell after the check asks the reference how many scenes it
takes to tell 0.38 from 0.50, that is until their intervals no longer overlap.
""")
code(r"""
def my_wilson(k, n, z=1.96):
    ### BEGIN SOLUTION
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)
    ### END SOLUTION
""")
code(r"""
checks.check(my_wilson, wilson_interval, [(9, 16), (12, 32), (0, 16), (16, 16), (3, 7, 2.58)],
             name="my_wilson")
n_apart = next(n for n in range(16, 2001, 16)
               if wilson_interval(round(0.38 * n), n)[1] < wilson_interval(round(0.50 * n), n)[0])
print(f"0.38 and 0.50 part at about {n_apart} scenes each")
""")
md(r"""
What session 19 did with this: it chose its one new leg on the 32 validation scenes, against the
shipped model measured on the same 32 (both with `tools/plan_quality.py --split val --episodes 32`,
which prints the interval too):

| run | plans aligned (32 validation scenes) | PSNR | SSIM | another block left | far from the goal | picked block still at its start | no new blob |
|---|---|---|---|---|---|---|---|
| session 18's shipped model (leg 12) | 0.38 [0.23, 0.55] | 18.64 | 0.733 | 16 | 12 | 10 | 6 |
| + 1,200 steps, locator weight 1.0 (shipped in session 19) | **0.41** [0.26, 0.58] | **18.71** | **0.737** | **14** | 12 | **8** | **5** |

One scene of 32 more, and better PSNR and SSIM: shipped, but inside each other's interval. Both are
far from the 0.80 target, which lies outside both intervals: that gap is real. On the benchmark's 16
test scenes the new model gives 18.74 dB / 0.738 / TTFD 4.4 and the same 0.56 as the old one.
""")
md(r"""
### Fitting or generalising?

At the end of session 19 the shipped model was measured once more, on the first 16 of its *own*
training scenes (`tools/plan_quality.py --split train --episodes 16`): it aligned on **12 of 16**
there (0.75), against 13 of 32 on validation scenes. A model that does much better on the scenes it
trained on than on new ones has fitted them more than it has learnt the task: a *generalisation
gap*, the usual sign of too few training scenes for the model. Two rates on two sets of scenes are
independent, and the interval of their difference $d = \hat p_1 - \hat p_2$ can be built from their
two Wilson intervals $[l_1, u_1]$ and $[l_2, u_2]$ (Newcombe's method):

$$\Big[\, d - \sqrt{(\hat p_1 - l_1)^2 + (u_2 - \hat p_2)^2},\;\;
d + \sqrt{(u_1 - \hat p_1)^2 + (\hat p_2 - l_2)^2} \,\Big].$$
""")
code(r"""
from ttlib.eval.rates import difference_interval, paired_sign_test

d, lo, hi = difference_interval(12, 16, 13, 32)
print(f"own training scenes minus validation scenes: {d:+.2f} [{lo:+.2f}, {hi:+.2f}]")
""")
md(r"""
The interval stays above zero: the gap is real, if its size is not known well. Two *models* on the
same scenes are another matter: they are paired, and a scene that both align, or neither, says
nothing about which is better. Only the scenes where they disagree do. If the models were equally
good, each disagreement would go either way with probability 1/2, so with $w$ scenes that only the
first aligns and $\ell$ that only the second does, the two-sided p-value of the exact sign test
(McNemar's) is

$$p = \min\Big(1,\; 2 \sum_{i=0}^{\min(w, \ell)} \binom{w + \ell}{i} 2^{-(w + \ell)}\Big).$$

Leg 12 and leg 13 disagreed on 3 of the 32 validation scenes (1 only leg 12 aligned, 2 only leg 13):
`python tools/compare_plans.py results/plan_quality_val32_leg12.txt results/plan_quality_val32_loc13.txt`
counts them from the two outputs.

**Exercise 11.** Write the sign test's p-value from the equation (`math.comb` gives the binomial
coefficient). With no disagreement at all, p is 1.
""")
code(r"""
import math


def my_sign_test(wins, losses):
    ### BEGIN SOLUTION
    n, k = wins + losses, min(wins, losses)
    return min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n)
    ### END SOLUTION
""")
code(r"""
checks.check(my_sign_test, paired_sign_test, [(1, 2), (0, 0), (5, 0), (8, 2), (0, 7), (12, 12)],
             name="my_sign_test")
print(f"leg 12 against leg 13 on 32 validation scenes: p = {paired_sign_test(1, 2):.2f}")
""")
md(r"""
Session 20 pulled the lever the gap points at: more scenes, not another loss weight. It recorded
1,500 more demonstrations (runs/data/train_more and train_extra, seeds 500-3,999) and a second task
on each of train_more's 500 scenes, and trained one more leg of 2,400 steps with leg 13's flags on
all of them: 2,800 clips of 1,900 scenes, against 800 clips of 400 scenes before.

| run (32 validation scenes) | aligned | PSNR | SSIM | another block left | far from the goal | picked block still at its start | no new blob |
|---|---|---|---|---|---|---|---|
| leg 13 (400 scenes; shipped in session 19) | 0.41 [0.26, 0.58] | 18.71 | 0.737 | 14 | 12 | 8 | **5** |
| leg 14: + 2,400 steps on 1,900 scenes (shipped) | **0.56** [0.39, 0.72] | **19.35** | **0.757** | **7** | **5** | **4** | 6 |

`tools/compare_plans.py` on the two outputs: both align 12 scenes, only leg 13 aligns 1, only leg 14
aligns 6, neither 13; the sign test gives p = 0.125. The best evidence any leg has had, but not yet
proof at 5 %: 32 more validation scenes would say more. The plans that carry the wrong block or put
it in the wrong place halved, and PSNR and SSIM rose more than any leg of sessions 17-19 moved them.
The leg took 3,001 s on a 2.0 GHz Xeon (fp32), and encoding the new clips into the latent cache
another ~22 minutes. The benchmark's test scenes do not echo the gain: there the new model gives
18.73 dB / 0.743 / TTFD 6.4 (leg 13: 18.74 / 0.738 / 4.4) and aligns on 8 of 16 in-distribution
scenes and 2 of 16 OOD ones (leg 13: 9 and 4). One and two scenes of 16, well inside the intervals,
but the other way: the course chose on validation, as section 9 says it should, and reports both.

The same 32 scenes also measured how many Heun steps a plan needs (`--steps`): at **15** instead
of 25 every scene got the same verdict (18 aligned; 19.31 dB, 0.755) in 4.6 s a plan against 9.6 s
(`tools/plan_time.py` alone: 5.7 s against 9.0 s),
and at 12, 17 aligned (19.27 dB, 0.752; 2 scenes lost, 1 gained). The benchmark keeps the issue's 25.
""")
md(r"""
Session 21 asked the question a skeptic asks of that table: was it the scenes, or only 2,400 more
steps? It recorded 1,000 more scenes (runs/data/train_wide, seeds 4,000-7,999, stage
`record_train_wide`) and trained two legs from leg 14 that differ in one thing only, their data:
the same flags, steps, learning rate and random seed, one on the 1,900 scenes leg 14 saw and one on
those plus the new ones (3,800 clips of 2,900 scenes). A *control* like this is the only way to tell
the two causes apart. Both ran on an AMD EPYC, where leg 14 was measured again first: every one of
the 32 validation scenes got the same verdict as on session 20's Xeon.

| run (32 validation scenes) | aligned | PSNR | SSIM | another block left | far from the goal | picked block still at its start | no new blob |
|---|---|---|---|---|---|---|---|
| leg 14 (1,900 scenes; shipped in session 20) | 0.56 [0.39, 0.72] | 19.35 | 0.757 | 7 | 5 | 4 | 6 |
| control: + 2,400 steps on the same 1,900 scenes | 0.56 [0.39, 0.72] | 19.43 | 0.759 | 7 | 6 | **3** | 5 |
| leg 15: + 2,400 steps on 2,900 scenes (shipped) | **0.69** [0.51, 0.82] | **19.72** | **0.767** | **6** | **5** | 4 | **2** |

On these 32 scenes more steps on the same scenes changed the verdict of 2, one each way, and more
scenes aligned every scene that leg 14 aligned and 4 more. Four disagreements, all one way:
""")
code(r"""
print(f"leg 14 against leg 15: p = {paired_sign_test(0, 4):.3f}   control against leg 15: p = {paired_sign_test(0, 4):.3f}")
d, lo, hi = difference_interval(22, 32, 5, 32)
print(f"leg 15, validation scenes minus OOD validation scenes: {d:+.2f} [{lo:+.2f}, {hi:+.2f}]")
""")
md(r"""
p = 0.125 is as small as four disagreements can make it (both tails, $2 \cdot 2^{-4}$): evidence,
not yet proof at 5 %. So the course measured 32 *more* validation scenes (seeds 1000032-1000063),
after the choice. On those, leg 14 aligns 20, the control 21 and leg 15 19. On all 64: **38, 39
and 41** (0.59, 0.61, 0.64), PSNR / SSIM 19.48 / 0.764, 19.58 / 0.768, 19.78 / 0.772, and the
paired tests give p = 0.45 (leg 15 against leg 14) and 0.75 (against the control). The first 32
scenes had already chosen earlier legs, and a rate measured on the scenes you chose on is too kind
(the winner's curse of section 9): the 4 to 0 was mostly their luck. Leg 15 stays shipped, as the
best on every figure, but the data cannot yet say whether scenes or steps did more.

The second line is a new measurement. `tools/plan_quality.py --ood` turns the validation
seeds into OOD scenes, four blocks that all look the same, so that OOD choices need not be made on
the benchmark's test scenes either. On 32 of them leg 14 aligns 6 and leg 15 5 (paired p = 1.00).
No language model can close that gap: when four blocks look alike, "the red cube" does not say
which one is meant, and a plan from words alone can only guess. Pointing at it can, and that is
what the gestures of notebook 03 add. On the benchmark's test scenes leg 15 gives 18.93 dB / 0.747 /
TTFD 7.3 and aligns 9 of 16 in-distribution scenes and 3 of 16 OOD ones (leg 14: 18.73 / 0.743 /
6.4, 8 and 2): the same direction as validation on every figure but TTFD.
""")
md(r"""
Session 22 took the scenes a larger step, as session 20's had been: a second task on train_wide's
1,000 scenes and 2,000 demonstrations on new ones (stages `record_train_wide_second` and
`record_train_vast`), then one leg from leg 15 with the same flags on 6,800 clips of 4,900 scenes.
It was measured on **64 fresh validation scenes** (seeds 1000064-1000127, `tools/plan_quality.py
--skip 64 --episodes 64`), because the first 64 had chosen before:

| run (64 fresh validation scenes) | aligned | PSNR | SSIM | another block left | picked block still at its start | far from the goal | no new blob |
|---|---|---|---|---|---|---|---|
| leg 15 (2,900 scenes; shipped) | 44, 0.69 [0.57, 0.79] | 19.40 | 0.766 | 11 | 7 | 7 | 10 |
| leg 16: + 2,400 steps on 4,900 scenes | 45, 0.70 [0.58, 0.80] | 19.47 | 0.767 | 11 | 8 | 7 | 6 |
| leg 17: + 2,400 more on the same 4,900 | 46, 0.72 [0.60, 0.81] | 19.65 | 0.772 | 11 | 7 | 6 | 7 |

Leg 16 against leg 15: seven scenes disagree, 4 to 3; leg 17 against leg 15: eight, 5 to 3:
""")
code(r"""
from ttlib.eval.rates import rate_with_interval

print(f"leg 15 against leg 16 on 64 fresh scenes: p = {paired_sign_test(3, 4):.2f}")
print(f"leg 15 against leg 17 on 64 fresh scenes: p = {paired_sign_test(3, 5):.2f}")
print("leg 15 on all 128 validation scenes:", rate_with_interval(41 + 44, 128))
""")
md(r"""
So 1.7 times the scenes bought nothing a test can see on new scenes, and leg 16 is not shipped: it
would cost `reproduce` about 70 more minutes (25 recording, 17 encoding, 30 training) for one
scene in 64. On 32 scenes both legs trained on (`--split train`) leg 16 aligns 27 and leg 15 23
(p = 0.125): the extra steps fit the scenes it saw a little better. Leg 17, 2,400 more steps on the
same 4,900 scenes, moves PSNR and SSIM up a little and alignment by one more scene. Session 20's gain
came from 400 to 1,900 scenes; from 2,900 on, neither more scenes nor more steps moves alignment
beyond what 64 scenes can tell apart, so what holds the plans back now is elsewhere (the model's
size, or its loss: the most frequent broken rule is still another block leaving its place).
""")
md(r"""
Session 23 asked which scenes fail, not how many. Sorted by the colour of the named block, the
shipped leg 15's plans on 128 validation scenes align 6 of 24 when it is **grey** and 79 of 104
otherwise; on 64 fresh scenes (seeds 1000152-1000215) 0 of 11 and 44 of 53. Without grey the plans
would be at 0.83, over the target. Looking at the grey plans, the block does move, to about the
right place, but faintly: the judge finds 34-47 % of a block where it needs 50 %, or a stacked
block's centre 4.3-5 px off where 4 are allowed.

Why grey? The diffusion loss is a squared error in latent space, and a block drawn wrong costs about
the square of how far its latent lies from the table's. Grey is the colour nearest the table:
""")
code(r"""
from ttlib.vdm.clips import block_tracks
from ttlib.vdm.frames import frames_to_tensor
from ttlib.vdm.model import block_contrasts, contrast_emphasis

rows = []
for d in demos:
    with torch.no_grad():
        z0 = ae.encode(frames_to_tensor(np.asarray(d.frames[:1])))
    starts, hw = block_tracks(d)[:1].float(), tuple(np.asarray(d.frames[0]).shape[:2])
    for block, c, f in zip(d.scene["blocks"], block_contrasts(z0, starts, hw)[0],
                           contrast_emphasis(z0, starts, hw)[0]):
        rows.append({"colour": block["colour"], "contrast": float(c), "factor": float(f)})
by_colour = pd.DataFrame(rows).groupby("colour").mean().sort_values("contrast")
display(by_colour.round(2))
""")
md(r"""
A grey block lies about half as far from the table as a blue one (on 300 training scenes, 3.3
against 7.5; `tools/block_contrast.py`), so drawing it at half strength costs the loss about a
quarter as much. `contrast_emphasis` gives each block a factor that evens this out,

$$f_n = \mathrm{clip}\Big(\big(\tfrac{\bar c}{c_n}\big)^2,\ 1,\ 4\Big), \qquad \bar c = \tfrac{1}{N}\textstyle\sum_m c_m,$$

and the block weights multiply each block's bump by it (`--block-contrast`).

**Exercise 12.** Write the factors of one scene's blocks from their contrasts `c` (a (N,) tensor).
""")
code(r"""
def my_contrast_factors(c, max_boost=4.0):
    ### BEGIN SOLUTION
    return ((c.mean() / c) ** 2).clamp(1.0, max_boost)
    ### END SOLUTION
""")
code(r"""
def ref_contrast_factors(c, max_boost=4.0):
    # a latent of table (0) with one block per contrast, each alone in its 4 x 4 pixel cell
    z = torch.zeros(1, 1, 16, 24)
    starts = torch.tensor([[[4.0 * (2 * n) + 1.5, 1.5] for n in range(len(c))]])
    for n, cn in enumerate(c):
        z[0, 0, 0, 2 * n] = cn
    return contrast_emphasis(z, starts, (64, 96), max_boost)[0]

checks.check(my_contrast_factors, ref_contrast_factors,
             [(torch.tensor([3.3, 7.5, 6.8, 5.4]),), (torch.tensor([5.0, 5.0]),),
              (torch.tensor([1.0, 9.0, 9.0]), 2.0)], name="my_contrast_factors")
""")
md(r"""
Two legs of 2,400 steps from leg 15 on session 22's 4,900 scenes tried it: one with the contrast
emphasis, one that also draws each clip in proportion to its named block's factor squared
(`ClipDataset.faint_pick_weights(2)`: 41 % of the clips then name a grey block instead of 12 %).
On 64 fresh validation scenes (seeds 1000152-1000215), against leg 15 and session 22's leg 16 (the
same flags without either change):

| leg (64 fresh validation scenes) | aligned | grey | not grey | PSNR | SSIM |
|---|---|---|---|---|---|
| leg 15 (shipped until session 23) | 44, 0.69 [0.57, 0.79] | 0 / 11 | 44 / 53 | 19.61 | 0.776 |
| leg 16: the same flags | 47, 0.73 [0.62, 0.83] | 0 / 11 | 47 / 53 | 19.74 | 0.780 |
| leg 18: + contrast emphasis | 47, 0.73 [0.62, 0.83] | 1 / 11 | 46 / 53 | 19.74 | 0.780 |
| leg 19: + faint clips drawn more often | **54, 0.84 [0.74, 0.91]** | **8 / 11** | 46 / 53 | **19.79** | **0.781** |

The emphasis alone moved one scene: reweighting the cells of a clip that comes once in eight is too
little. Drawing the grey clips more often fixed grey and cost the other colours nothing. Those 64
scenes shaped leg 19, so it was measured on 64 more (seeds 1000216-1000279): 50 against leg 15's 43,
grey 7 of 8 against 3 of 8.
""")
code(r"""
print(f"leg 19 against leg 15, scenes 1000152-1000215 (11 to 1): p = {paired_sign_test(1, 11):.3f}")
print(f"leg 19 against leg 16, the same scenes (9 to 2):        p = {paired_sign_test(2, 9):.3f}")
print(f"leg 19 against leg 15, scenes 1000216-1000279 (10 to 3): p = {paired_sign_test(3, 10):.3f}")
print("leg 19 on the 128:", rate_with_interval(54 + 50, 128), "| leg 15:", rate_with_interval(44 + 43, 128))
""")
md(r"""
Leg 19 was shipped in session 23. Over the 128 scenes it aligns 0.81: for the first time the
interval lies around the 0.80 target, not below it. On the benchmark's 16 test scenes it aligned 12,
against leg 15's 9.

Session 24 ran leg 19's recipe twice more, each leg from the last (legs 20 and 21, 1,639 s and
1,307 s), and measured each on scenes no leg had been chosen on:

| 64 fresh validation scenes | leg 19 | the new leg | scenes only leg 19 / only the new leg aligns |
|---|---|---|---|
| seeds 1000280-1000343, leg 20 | 47, 0.73 [0.62, 0.83], 19.56 / 0.760 | 50, 0.78 [0.67, 0.86], 19.68 / 0.765 | 1 / 4 |
| seeds 1000368-1000431, leg 21 | 53, 0.83 [0.72, 0.90], 19.86 / 0.783 | **58, 0.91 [0.81, 0.96]**, 19.89 / 0.785 | 0 / 5 |
""")
code(r"""
print(f"leg 20 against leg 19 (4 to 1): p = {paired_sign_test(1, 4):.3f}")
print(f"leg 21 against leg 19 (5 to 0): p = {paired_sign_test(0, 5):.3f}")
print("leg 19 on all 192 validation scenes since session 23:", rate_with_interval(54 + 50 + 47, 192))
""")
md(r"""
Neither test is at 5 %, but every figure moved the same way, and leg 21 is shipped: the profile's
`stage1_locate` now ends with leg 19's leg three times. Leg 19 itself aligned 0.73 on the first of
those sets and 0.83 on the second: 64 scenes still move a rate by ten points, which is why the
course compares two models on the *same* scenes, scene by scene. What is left: another block leaving
its place (the most broken rule now), a block placed a few pixels off its goal, and OOD scenes,
where no words can say which of four look-alike blocks is meant.
""")
md(r"""
## 10 · Where SSIM is lost

One target is still missed: V+L beats copying the first frame on PSNR and TTFD, not on SSIM (0.750
against 0.795 on the benchmark's test scenes, session 23). How can a "plan" that imagines nothing
win? SSIM is an average over local 11 x 11 windows, and in most windows of a clip nothing moves: the
table and the blocks not yet touched. There, the copy is *exact*, and a decoded plan is at best as
good as the autoencoder. Split the windows of frames $1..T-1$ by whether the expert's clip changed
any pixel in them (`ttlib.eval.video.moving_windows`), and the average splits with them:

$$\mathrm{SSIM} = (1 - f)\, S_\text{still} + f\, S_\text{moving}, \qquad f = \text{the share of windows that see a change}.$$

Copying gets $S_\text{still} = 1$, so a plan wins on SSIM only if what it gains where things move
outweighs what it loses where nothing does. For the plan above:
""")
code(r"""
from ttlib.eval.video import moving_windows, ssim_by_region, ssim_map
from ttlib.vdm.frames import to_uint8

as_video = lambda v: torch.as_tensor(np.asarray(v)).permute(0, 3, 1, 2)[None]
with torch.no_grad():
    recon = to_uint8(ae.decode(ae.encode(as_video(truth)[0])))[None]
rows = {"copy the first frame": as_video(np.repeat(truth[:1], len(truth), 0)),
        "autoencoder of the truth": recon, "stage 0": as_video(plan_0), "V+L": as_video(plan_vl)}
display(pd.DataFrame({k: ssim_by_region(v, as_video(truth)) for k, v in rows.items()}).T.round(3))

t = len(truth) - 1                                     # the last frame: where the most has moved
moving = moving_windows(as_video(truth))[0, t - 1]
fig, axes = plt.subplots(1, 3, figsize=(10, 2.2))
for ax, (name, v) in zip(axes, [("copy", rows["copy the first frame"]), ("V+L", rows["V+L"])]):
    m = ssim_map(v[0, t:t + 1].float() / 255, as_video(truth)[0, t:t + 1].float() / 255).mean(1)[0]
    ax.imshow(m, vmin=0, vmax=1, cmap="viridis"); ax.set_title(f"SSIM map, {name}", fontsize=9); ax.axis("off")
axes[2].imshow(moving, cmap="gray"); axes[2].set_title("windows that see a change", fontsize=9)
axes[2].axis("off");
""")
md(r"""
**Exercise 13.** Write `my_moving_windows(video, change, size)`: from one video (T, 3, H, W) in
[0, 1], the (T - 1, H - size + 1, W - size + 1) boolean map of the windows of frames 1..T-1 that hold
at least one pixel whose mean absolute difference from frame 0 over the colours exceeds `change`.
(Hint: "any pixel in the window" is a max-pool with stride 1.)
""")
code(r"""
import torch.nn.functional as F

def my_moving_windows(video, change=0.04, size=11):
    ### BEGIN SOLUTION
    changed = ((video[1:] - video[:1]).abs().mean(1) > change).float()
    return F.max_pool2d(changed[:, None], size, 1)[:, 0] > 0
    ### END SOLUTION
""")
code(r"""
clip = as_video(truth)[0].float() / 255
checks.check(my_moving_windows, lambda v, c=0.04, s=11: moving_windows(v[None], c, s)[0],
             [(clip,), (clip, 0.1), (clip, 0.02, 7)], name="my_moving_windows")
""")
md(r"""
On 24 validation scenes (seeds 1000344-1000367) with leg 19 (shipped when it ran), `tools/detail_probe.py`
(results/detail_probe_val24.txt) gives, for frames 1..T-1, with 35 % of the windows moving:

| frames 1..T-1 | SSIM | where nothing moved | where something did | aligned |
|---|---|---|---|---|
| copy the first frame | 0.777 | 1.000 | 0.371 | 0 / 24 |
| autoencoder of the expert's clip | 0.954 | 0.970 | 0.925 | 24 / 24 |
| V+L plans | 0.757 | 0.914 | 0.472 | 19 / 24 |
| + the live frame's lost detail, gated | 0.759 | 0.922 | 0.463 | 19 / 24 |
| + still cells pulled onto the first frame's latent ($\kappa$ = 0.3) | 0.771 | 0.941 | 0.461 | 19 / 24 |
| + the same, $\kappa$ = 0.6 | 0.782 | 0.955 | 0.466 | 17 / 24 |

The plans beat copying where things move (0.47 against 0.37) and lose where nothing does (0.91
against 1.00), and the still windows are two thirds of the clip. Two fixes were tried that use the
live frame, which every plan is given anyway:

* the **detail** the autoencoder lost on the live frame, $r = x_0 - \mathcal{D}(\mathcal{E}(x_0))$, is
  exact, and can be added back wherever the plan still shows the first frame,
  $x_t = \mathcal{D}(z_t) + m_t\, r$ with $m_t = \exp(-(|\mathcal{D}(z_t) - \mathcal{D}(\mathcal{E}(x_0))| / \tau)^2)$.
  It wins 0.002: the still windows are not lost to blur;
* pulling the latent cells that *nearly* show the first frame onto it wins up to 0.025, but at
  $\kappa$ = 0.6 it also pulls faint moves back, and 2 plans of 24 lose their block.

So of the 0.086 the plans lose on still windows, the decoder's blur is about 0.01: most of the
rest is the plan's latents drifting a little off the first frame's where nothing should move (the
pull at $\kappa$ = 0.6 brings the still windows to 0.955, near the autoencoder's 0.970). A pull
cannot tell that drift from a faint move, which is why it costs plans: one fix buys nothing, the
other buys SSIM with alignment. (Section 11 finds that a *near-hard* pull can tell them apart, and
`generate` now uses it.) The benchmark prints the two halves for every model (`ssim_still`,
`ssim_moving`).

Where does the drift come from? The motion weights of section 9 weigh the cells that change more
than the table, so the loss cares less about keeping the table still. A leg without them (leg 22:
1,200 steps from leg 21 with `--motion-weight 0`) raised both halves by 0.014 on 24 scenes, and
aligned 51 of 64 fresh scenes against leg 21's 55: the weights buy alignment with the
background's SSIM. **Exercise 14 (open).** Design a weight that keeps the moved block's share of the
loss and still gives the table a floor. What would you measure to tell it worked?
""")
md(r"""
## 11 · The static camera: what nothing moved shows the first frame

The camera never moves, so wherever a plan leaves the scene alone it should show the live frame
*exactly*. Section 10 found two reasons it does not: the decoder's blur (small) and the latents'
drift (most of it). Is the drift separable from motion? `tools/still_separation.py` measures, per
latent cell and frame, how far a plan's latent is from the first frame's,
$c_t = \overline{|z_t - z_0|}$ (the mean over the 4 channels), grouped by how much the expert's clip
changed that cell (24 validation scenes, results/still_separation_val24.txt):

| the expert's clip changed the cell by | share of cells | the plan's $c_t$: median | 90 % below |
|---|---|---|---|
| less than 0.05 | 0.24 | 0.13 | 0.27 |
| 0.05 to 0.3 | 0.50 | 0.15 | 0.39 |
| 0.3 to 1 | 0.09 | 0.70 | 1.64 |
| more than 1 | 0.17 | 1.61 | 2.67 (10 % below 0.70) |

So a threshold near 0.5 splits them. Section 10's pull, $g = \exp(-(c/\kappa)^2)$, is soft: it pulls
a cell that changed by $\kappa$ 63 % of the way back, and a grey block arriving on the grey table is
such a cell. A **near-hard gate** leaves it alone:

$$z_t \leftarrow z_t + g_t\,(z_0 - z_t), \qquad g_t = \sigma\!\left(\frac{\kappa - c_t}{\kappa / 10}\right),$$

then the decoder's lost detail is restored where the decoded plan shows the decoded first frame,
$x_t = \mathcal{D}(z_t) + m_t\,(x_0 - \mathcal{D}(z_0))$ as in section 10. This is
`ttlib.vdm.still.keep_still`, and `generate(..., keep_still=...)` applies it (the profile's
`vdm.sampler.keep_still`, $\kappa = 0.6$, $\tau = 0.1$; `keep_still=False` decodes plainly). It uses
only the live frame, which every plan is given; it never sees the expert's video.
""")
code(r"""
from ttlib.vdm.still import keep_still, snap_still_cells

plain, z = generate(ep.frames[0], ep.prompt, steps=steps, seed=0, model=vl_model, autoencoder=ae,
                    keep_still=False, return_latents=True)
first_t = torch.as_tensor(ep.frames[0]).permute(2, 0, 1)[None]
with torch.no_grad():
    z0 = ae.encode(first_t)
    change = (z[0] - z0).abs().mean(1)                    # c_t, (T, h, w)
    kept = to_uint8(keep_still(z[0], first_t, ae, kappa=0.6, tau=0.1)).permute(0, 2, 3, 1).numpy()
kept[0] = ep.frames[0]
t = len(truth) - 1
fig, axes = plt.subplots(1, 5, figsize=(13, 2.2))
panels = [(plain[t], "plain plan"), (change[t].numpy(), "c_t (latent change)"),
          ((change[t] < 0.6).numpy(), "cells put onto z_0"), (kept[t], "keep_still"), (truth[t], "expert")]
for ax, (im, title) in zip(axes, panels):
    ax.imshow(im, **({"cmap": "magma"} if im.ndim == 2 else {})); ax.set_title(title, fontsize=9); ax.axis("off")
display(pd.DataFrame({name: ssim_by_region(as_video(v), as_video(truth))
                      for name, v in [("plain", plain), ("keep_still", kept)]}).T.round(3))
""")
md(r"""
**Exercise 15.** Write `my_snap_still_cells(latents, first_latent, kappa)`: latents (T, C, h, w), the
first frame's latent (1, C, h, w); return the latents with the near-hard gate above applied, frame by
frame.
""")
code(r"""
def my_snap_still_cells(latents, first_latent, kappa):
    ### BEGIN SOLUTION
    change = (latents - first_latent).abs().mean(-3, keepdim=True)
    gate = torch.sigmoid((kappa - change) / (kappa / 10))
    return latents + gate * (first_latent - latents)
    ### END SOLUTION
""")
code(r"""
checks.check(my_snap_still_cells, snap_still_cells,
             [(z[0], z0, 0.5), (z[0], z0, 0.2), (z0 + 0.1 * torch.randn(3, *z0.shape[1:]), z0, 0.5)],
             name="my_snap_still_cells")
""")
md(r"""
$\kappa$ was chosen on 24 validation scenes (seeds 1000344-1000367, shipped V+L = leg 21,
results/detail_probe_val24_session25.txt), frames 1..T-1:

| decoding | SSIM | still | moving | aligned |
|---|---|---|---|---|
| copy the first frame | 0.777 | 1.000 | 0.371 | 0 / 24 |
| plain | 0.760 | 0.916 | 0.477 | 21 / 24 |
| soft pull, one gate per cell from $\max_t c_t$, $\kappa$ = 1.5 | 0.770 | 0.937 | 0.467 | 16 / 24 |
| near-hard, $\kappa$ = 0.35, + detail | 0.777 | 0.945 | 0.472 | 21 / 24 |
| near-hard, $\kappa$ = 0.5, + detail | 0.784 | 0.954 | 0.475 | 21 / 24 |
| near-hard, $\kappa$ = 0.6, + detail (run after the check below) | 0.786 | 0.957 | 0.475 | 21 / 24 |
| near-hard, $\kappa$ = 0.7 | 0.775 | 0.939 | 0.479 | 18 / 24 |

and then checked once on 64 fresh validation scenes (seeds 1000520-1000583,
results/detail_probe_val64_session25.txt), with the rule fixed before: keep $\kappa$ = 0.5 if it aligns no
fewer plans than the plain decoding. All frames:

| decoding | PSNR | SSIM | still | moving | aligned |
|---|---|---|---|---|---|
| copy the first frame | 17.78 | 0.793 | 1.000 | 0.371 | 0 / 64 |
| plain | 19.88 | 0.776 | 0.913 | 0.465 | 58 / 64 |
| near-hard $\kappa$ = 0.5 + detail | 20.07 | **0.796** | 0.952 | 0.460 | 58 / 64 |

The still windows come to 0.952, near the autoencoder's own 0.970, and the plans lose no
alignment. With $\kappa$ = 0.5, 64 further validation scenes (1000584-1000647,
`tools/plan_quality.py`) gave 0.803 against copying's 0.798. Then $\kappa$ = 0.6 was checked against
0.5 on 64 more fresh scenes (1000648-1000711, results/detail_probe_val64b_session25.txt), with the
rule: no fewer aligned, and more SSIM:

| decoding | PSNR | SSIM | still | moving | aligned |
|---|---|---|---|---|---|
| copy the first frame | 17.80 | 0.796 | 1.000 | 0.373 | 0 / 64 |
| plain | 19.71 | 0.772 | 0.906 | 0.458 | 48 / 64 |
| near-hard $\kappa$ = 0.5 + detail | 19.92 | 0.793 | 0.946 | 0.455 | 48 / 64 |
| near-hard $\kappa$ = 0.6 + detail | 19.95 | **0.795** | 0.949 | 0.455 | **49** / 64 |

so the profile's $\kappa$ is 0.6; on this set the plans still trail copying. On 64 test scenes
(2000000-2000063, which hold the benchmark's 16) they give **0.803 against copying's 0.802**, with
52 of 64 aligned (the benchmark's 16 scenes: 0.791 against 0.795). So on held-out scenes the
plans now stand level with copying on SSIM, a little ahead on some sets and a little behind on
others; they do not beat it. Nor is what is left a matter of timing: read the expert's episode
at stretched times and uniform time fits 18 of 24 plans best, and each plan at its best stretch
gains 0.003 (`tools/timing_probe.py`, results/timing_probe_val24.txt). Note what this is and is not: the model is the same, only its decoding changed, and the
moving windows (where a plan must win) did not improve. **Exercise 16 (open).** A cell the arm passes
over changes a lot at some frames and not at others; the gate is per frame, so it snaps the cell
back once the arm has left. When is that right, and when would it erase something the plan did
(think of a block pushed by accident)?
""")
md(r"""
## 12 · Level, ahead or behind? A paired interval

On the benchmark's 16 test scenes V+L's SSIM and copying's differ by a few thousandths. Is that a
gap? Both are scored on the *same* scenes, so compare them scene by scene: the differences
$d_i = a_i - b_i$ (V+L's SSIM on scene $i$ minus copying's) carry the evidence, and what varies from
scene to scene (a hard scene is hard for both) cancels. The **percentile bootstrap** asks how much
their mean would move on another draw of scenes: draw $n$ of the $d_i$ with replacement, take the
mean, repeat $R$ times, and read the 2.5 % and 97.5 % quantiles of those means:

$$\bar d = \frac{1}{n}\sum_i d_i, \qquad \bar d^{*(r)} = \frac{1}{n}\sum_{j=1}^n d_{I_{rj}},\ I_{rj} \sim U\{1..n\},
\qquad [\,q_{0.025}(\bar d^{*}),\ q_{0.975}(\bar d^{*})\,]$$

An interval that holds 0 says these scenes cannot tell the two apart. (A rate, such as aligned or
not, has its own tools: the Wilson interval and the paired sign test of section 9.)

**Exercise 17.** Write it. Use `rng = np.random.default_rng(seed)` and draw all the indices at once,
`rng.integers(0, n, size=(resamples, n))`, so that your interval matches the library's draw for draw.
Return a dict with `difference`, `low`, `high`, `scenes_ahead` (how many $d_i > 0$),
`scenes_behind` (how many $d_i < 0$), `scenes`, and `sign_test_p`: section 9's `paired_sign_test` on
those two counts, which asks another question: is a scene more often won than lost, however large
the wins?
""")
code(r"""
def my_paired_mean_difference(a, b, level=0.95, resamples=10_000, seed=0):
    ### BEGIN SOLUTION
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    draws = np.random.default_rng(seed).integers(0, len(d), size=(resamples, len(d)))
    means = d[draws].mean(1)
    low, high = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    ahead, behind = int((d > 0).sum()), int((d < 0).sum())
    return {"difference": float(d.mean()), "low": float(low), "high": float(high),
            "scenes_ahead": ahead, "scenes_behind": behind, "scenes": len(d),
            "sign_test_p": paired_sign_test(ahead, behind)}
    ### END SOLUTION
""")
code(r"""
from ttlib.eval.rates import paired_mean_difference
rng = np.random.default_rng(3)
_a = rng.uniform(0.6, 0.9, 16)
checks.check(my_paired_mean_difference, paired_mean_difference,
             [(_a + 0.01, _a), (_a + rng.normal(0, 0.02, 16), _a), (_a[:5], _a[5:10], 0.9, 500, 1)],
             name="my_paired_mean_difference")
""")
md(r"""
`bench vdm` stores each scene's SSIM and PSNR (`per_scene`) and this comparison (`VL_minus_copy`).
Below: the 16 differences, and the bootstrap's means with the interval.
""")
code(r"""
import json
res_path = config.REPO_ROOT / "results" / "vdm.json"
scores = json.loads(res_path.read_text()).get("per_scene") if res_path.exists() else None
if scores is None:
    print("no per-scene scores in results/vdm.json yet: run `python -m ttlib bench vdm --json results/vdm.json`")
else:
    a, b = np.array(scores["VL"]["ssim"]), np.array(scores["copy_first_frame"]["ssim"])
    d = paired_mean_difference(a, b)
    draws = np.random.default_rng(0).integers(0, len(a), size=(10_000, len(a)))
    fig, ax = plt.subplots(1, 2, figsize=(10, 3))
    ax[0].bar(range(len(a)), a - b, color=["tab:green" if x > 0 else "tab:red" for x in a - b])
    ax[0].axhline(0, color="k", lw=0.8)
    ax[0].set(xlabel="scene", ylabel="SSIM: V+L minus copying", title="per scene")
    ax[1].hist((a - b)[draws].mean(1), bins=60, color="tab:blue")
    for x in (d["low"], d["high"]):
        ax[1].axvline(x, color="k", ls="--")
    ax[1].axvline(0, color="tab:red")
    ax[1].set(xlabel="mean difference", title="bootstrap means, 95 % interval dashed")
    plt.tight_layout()
    print(f"V+L minus copying, SSIM: {d['difference']:+.4f} [{d['low']:+.4f}, {d['high']:+.4f}], "
          f"ahead on {d['scenes_ahead']} of {d['scenes']} scenes, sign test p = {d['sign_test_p']:.3f}")
""")
md(r"""
**What it says here** (session 26; the model and its decoding as in section 11):

| scenes | SSIM, V+L minus copying | ahead / behind | sign test | PSNR, V+L minus copying |
|---|---|---|---|---|
| the benchmark's 16 test scenes (`bench vdm`) | -0.004 [-0.026, +0.011] | 9 / 7 | p = 0.80 | +2.08 [+1.43, +2.68] dB |
| 64 test scenes, 2000000-2000063 (`tools/plan_quality.py --split test --episodes 64`) | +0.001 [-0.008, +0.010] | 42 / 22 | p = 0.017 | +2.28 [+1.97, +2.59] dB |
| the same 16, leg 23 (session 28, section 13) | -0.0003 [-0.023, +0.015] | 11 / 5 | p = 0.21 | +2.12 [+1.52, +2.63] dB |
| the same 64, leg 23 (session 28) | +0.004 [-0.005, +0.011] | 44 / 20 | p = 0.004 | +2.38 [+2.09, +2.67] dB |
| the same 16, leg 24 (session 29, section 13) | **+0.010 [+0.002, +0.018]** | 12 / 4 | p = 0.077 | +2.44 [+2.06, +2.86] dB |
| the same 64, leg 24 (session 29) | **+0.011 [+0.004, +0.017]** | 44 / 20 | p = 0.004 | +2.55 [+2.29, +2.82] dB |

On PSNR V+L is ahead beyond doubt. On SSIM the mean cannot be told from copying's on either set:
the 0.004 the benchmark's 16 scenes fall short by is well inside their interval. Scene by scene, on
64 scenes, V+L wins about two scenes in three, and that is unlikely to be luck (p = 0.017); the
scenes it loses, it loses by more (an arm drawn in the wrong place costs much more SSIM than a
well-placed one gains). The two tests answer different questions, and a report should say which one
it quotes. Nothing was chosen on these scenes. That was leg 21 (the first two rows); with leg 24
(the last two), which aligns more plans, the mean is ahead on both sets with intervals clear of 0.

The plot above shows how: on the benchmark's 16 scenes one plan, seed 2000009 ("stack the blue
cylinder on top of the blue cube"), moved the wrong block and loses 0.140 by itself; the other 15
are ahead by +0.005 on average. Split by the judge's verdict (the same 64 scenes,
results/plan_quality_test64_session26.txt), the
52 aligned plans beat copying by **+0.014** SSIM on average (ahead on 40 of them), and the 12 that
are not aligned lose by **-0.053** (ahead on 2).

**Exercise 18 (open).** Why does a plan that moves the wrong block, or none, cost so much more SSIM
than a right one gains? What does that say about where the next gain in SSIM is: a sharper arm, or
more plans that do what was asked?
""")
md(r"""
## 13 · Colour twins: the block only the shape word names

A scene draws its four blocks from 8 colours x 2 shapes without repeating a look. So the block a
prompt names shares its colour with another block of the scene, its **colour twin** (the same
colour, the other shape), whenever one of the other three happens to be that one look of the 15
left:

$$P(\text{twin}) = \frac{N - 1}{2C - 1} = \frac{3}{15} = 0.2 .$$

In such a scene "the blue cylinder" and "the blue cube" differ by one word, and only that word says
which block moves. Section 12 found that the plans that lose against copying are the misaligned
ones. Sorting those plans by what they moved shows which word they failed to read.

**Exercise 19.** Write `my_colour_twin(scene, i)`: the index of the other block of block `i`'s
colour, or `None` when there is none. In an OOD scene (four identical blocks) there is no twin to
name: return `None`.
""")
code(r"""
def my_colour_twin(scene, i):
    ### BEGIN SOLUTION
    if scene.ood:
        return None
    twins = [j for j, b in enumerate(scene.blocks) if j != i and b.colour == scene.blocks[i].colour]
    return twins[0] if twins else None
    ### END SOLUTION
""")
code(r"""
from ttlib.sim.tasks import colour_twin, sample_episode_spec, regular_prompt

_scenes = [sample_episode_spec(s)[0] for s in range(1_000_000, 1_000_040)]
checks.check(my_colour_twin, colour_twin, [(sc, i) for sc in _scenes[:20] for i in range(4)] +
             [(sample_episode_spec(2, ood=True)[0], 0)], name="my_colour_twin")
specs = [sample_episode_spec(s) for s in range(1_000_000, 1_000_400)]
share = np.mean([colour_twin(sc, t.pick) is not None for sc, t in specs])
print(f"validation scenes whose named block has a colour twin: {share:.3f} (3/15 = {3 / 15:.3f})")
""")
md(r"""
Three of them, as the model sees them (64 x 96): the named block and its twin are one colour, a
square or a disc of a few pixels.
""")
code(r"""
world = World(image_hw=P.sim.image_hw)
twin_specs = [(sc, t) for sc, t in specs if colour_twin(sc, t.pick) is not None][:3]
fig, axes = plt.subplots(1, 3, figsize=(12, 3))
for ax, (sc, t) in zip(axes, twin_specs):
    world.reset(sc)
    ax.imshow(world.observation()["frame"]); ax.set_axis_off()
    ax.set_title(regular_prompt(sc, t, world.camera), fontsize=8)
world.close()
plt.tight_layout()
""")
md(r"""
`bench vdm` splits its in-distribution regular plans the same way (`alignment_by_twin`):
""")
code(r"""
res_path = config.REPO_ROOT / "results" / "vdm.json"
split = json.loads(res_path.read_text()).get("alignment_by_twin") if res_path.exists() else None
if split is None:
    print("no twin split in results/vdm.json yet: run `python -m ttlib bench vdm --json results/vdm.json`")
else:
    display(pd.DataFrame({k: {"colour twin": f"{a['twin']['aligned']} / {a['twin']['plans']}",
                              "no twin": f"{a['no_twin']['aligned']} / {a['no_twin']['plans']}"}
                          for k, a in split.items()}).T)
""")
md(r"""
**What it says here** (session 27). The V+L shipped until session 28 (leg 21), split by `tools/plan_quality.py` (which now
prints this split) and `tools/wrong_block.py` (which names the block a misaligned plan moved):

| scenes | named block has a colour twin | no twin |
|---|---|---|
| 64 test scenes, 2000000-2000063 | **5 / 14** aligned, SSIM minus copying -0.044 | **47 / 50**, +0.014 |
| 4 sets of 64 validation scenes (1000368-431, 456-519, 584-647, 712-775) | 25 / 39 | 206 / 217 |

Of the 6 test plans that moved a wrong block, 4 moved the named block's twin, one moved the
reference, which was the twin as well ("stack the blue cylinder on top of the blue cube"), and one
a block of the named block's shape and the reference's colour. The model reads colour and mostly
ignores shape; and since a misaligned plan costs far more SSIM than an aligned one gains
(section 12), the twin scenes are where the SSIM against copying is lost.

A leg aimed at them (`tools/vl_continue_run.py ... --twin-oversample 2 --data ...,train_twin`,
1,200 steps): 1,000 *twin tasks* (`ttlib.sim.tasks.twin_task_spec`: on a training scene, a task
that picks the twin, with the same relation and reference where that is feasible), and every clip
whose named block has a twin drawn twice as often. On 64 fresh validation scenes (1000712-1000775;
the rule, fixed before: ship if it aligns more and its PSNR and SSIM are not lower):

| | aligned | colour twin | no twin | SSIM | PSNR |
|---|---|---|---|---|---|
| V+L shipped then (leg 21) | **60 / 64** | 6 / 9 | 54 / 55 | 0.817 | 20.28 |
| leg 22 | 59 / 64 | 7 / 9 | 52 / 55 | 0.818 | 20.34 |

One twin scene more, two others fewer (both by a hair: a new blob just under the half block it needs, and a
block 4.8 px from its goal where 4 is allowed). **Not shipped**; nine twin scenes are too few to
tell a gain on them.

**Leg 23 (session 28)** asked the data question of Exercise 20 below. 441 of the 1,000 twin tasks
had no demonstration on their scene in the leg's folders, so `reproduce`'s `record_train_twin_pair`
recorded those scenes' own demonstrations: now every twin task sits beside a clip from the same
first frame whose prompt differs only in the shape word (and where the roles swap, in which block
is the reference). The leg: 2,400 steps from the shipped model, twin clips drawn twice as often.
The rule, fixed before: ship if, on 64 fresh validation scenes and 32 twin-only ones after them, it
aligns more of the 96, with PSNR and SSIM on the 64 no lower.

| | 64 fresh (1000922-1000985) | of them twin | SSIM / PSNR | 32 twin-only (1000989-1001110) | SSIM there |
|---|---|---|---|---|---|
| V+L shipped before | 54 | 12 / 18 | 0.798 / 20.01 | 17 (0.53) | 0.763 |
| leg 23 | **56** | **14 / 18** | 0.799 / 20.09 | **25 (0.78)** | **0.795** |

On the twin-only scenes 11 plans aligned only with leg 23 and 3 only with the old model (sign test
p = 0.057), and SSIM minus copying went from -0.040 [-0.062, -0.020] to -0.008 [-0.026, +0.008].
**Leg 23 is shipped.** Pairs that differ in one word taught the shape word what 1,200 steps of
unpaired twin tasks (leg 22) had not.
On the 64 test scenes it aligns 56 against 52, the twin scenes 10 of 14 against 5 of 14, and its
SSIM beats copying's by +0.004 [-0.005, +0.011] (ahead on 44 of 64): nearer, not yet clear of 0.

Does it read the shape word, or did it learn those scenes some other way? `tools/twin_swap_probe.py`
asks directly: in each twin scene, two plans from the same first frame and the same noise, one for
the scene's prompt and one with the twin as the pick ("stack the grey cube on top of the grey
cylinder" against "stack the grey cylinder on top of the grey cube"). The prompts differ in the
shape word alone; a plan *chose* its block when that block kept less of itself than its twin did.
On the 32 twin-only scenes above:

| | own prompt chose its block | twin's prompt chose its block | both: the shape word switched the block |
|---|---|---|---|
| leg 21 | 19 / 32 | 16 / 32 | **3 / 32** |
| leg 23 | 26 / 32 | 23 / 32 | **17 / 32** |
| leg 24 (session 29) | 28 / 32 | 25 / 32 | **21 / 32** |

Leg 21 moved the same block whichever shape the prompt named (its 19 + 16 is 32 + 3); leg 23
switches it in 17 scenes (15 scenes to 1, sign test p = 0.0005), and leg 24 (below) in 21 (5 to 1,
p = 0.22).

**Leg 24 (session 29)** took the data half further: 1,000 more twin tasks on later training scenes
(`reproduce`'s `record_train_twin_second`) and their scenes' demonstrations
(`record_train_twin_second_pair`), 2,000 clips more, with the twin clips no longer drawn twice as
often (there are now enough of them to keep about leg 23's share of the draws). The same rule, on
scenes no model had been chosen on:

| | 64 fresh (1001111-1001174) | of them twin | SSIM / PSNR | SSIM minus copy | 32 twin-only (1001175-1001329) |
|---|---|---|---|---|---|
| leg 23 (shipped before) | 53 | 9 / 15 | 0.801 / 19.99 | +0.000 [-0.009, +0.009] | 23 (0.72) |
| leg 24 | **60** | **13 / 15** | **0.810 / 20.31** | **+0.009 [+0.003, +0.015]** | **27 (0.84)** |

8 plans of the 64 aligned only with leg 24 and 1 only with leg 23 (sign test p = 0.039). **Leg 24
is shipped.** On these 64 scenes its SSIM beats copying's with an interval clear of 0, the first
model to do so on a fresh set: more aligned plans, as section 12 predicted, not a sharper arm.

**Exercise 20 (open).** Colour covers every pixel of a block; shape is its outline, a few pixels at
64 x 96 and less than one cell of the 16 x 24 latent. Why would a model trained to denoise learn
colour first? Leg 23 answered the data half: twin pairs whose two prompts share everything but
the shape word. In 15 of the 32 scenes it still moved the same block for both prompts, and leg 24's
1,000 more pairs answered part of that: what would you try next for the rest (more pairs on new scenes, a loss that compares the pair's two plans, a
larger latent so that a shape is more than one cell), and how would you measure it?
""")
md(r"""
The benchmark runs all of this on held-out test scenes, in distribution and OOD, with regular and
deictic prompts: `python -m ttlib bench vdm --json results/vdm.json`. Its last result, if there is one:
""")
code(r"""
import json
res_path = config.REPO_ROOT / "results" / "vdm.json"
if res_path.exists():
    from ttlib.bench.vdm import report
    print(report(json.loads(res_path.read_text())))
else:
    print("no results/vdm.json yet: run `python -m ttlib bench vdm --json results/vdm.json`")
""")
md(r"""
**Exercise 5 (open).** Deictic prompts ("put this to there") name no block. Compare the alignment of
V+L plans under regular and deictic prompts in the table above: what should a model do with "this"
when nothing points at it? Notebook 03 adds the pointing.
""")

write("solutions/02_svd_finetuning.ipynb", C)
