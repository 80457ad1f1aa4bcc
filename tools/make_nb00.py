import sys
sys.path.insert(0, "tools")
from nbbuild import write

C = []
md = lambda s: C.append(("md", s))
code = lambda s: C.append(("code", s))

md(r"""
# 00 · The tabletop world

*This&That* learns from demonstrations in a simulated tabletop: a Franka arm, four blocks, and
pick-and-place tasks such as *"stack the magenta cylinder on top of the black cube"*. The paper used
Isaac Gym (appendix, "Simulation Experiment Details"); this course rebuilds the same world in
**pybullet**, which installs with pip and runs on a laptop CPU.

In this notebook you meet everything later notebooks learn from:

1. the world: a Panda at a table, four 5 cm blocks (cubes and cylinders, 8 colours), a 64 x 96 camera;
2. scenes drawn from a seed, including **out-of-distribution (OOD)** scenes of four identical blocks;
3. the five relations and the three kinds of prompt: regular, deictic (*"put this to there"*) and OOD;
4. a scripted expert's demonstration, with the two **gesture points** recorded for free;
5. the paper's **success metrics**, which you write yourself (exercise).
""")
code(r"""
import numpy as np
import matplotlib.pyplot as plt
import pandas as pd
from IPython.display import display

from ttlib import config
from ttlib.sim.world import World
from ttlib.sim import tasks, metrics
from ttlib.sim.demo import run_expert_episode
from ttlib.data import episodes
from ttlib.widgets.video import filmstrip, video_html

P = config.profile()
print("profile:", P.name, "| image size (H, W):", P.sim.image_hw)
""")
md(r"""
## 1 · One scene

A scene is a pure function of one integer **seed**: `sample_episode_spec(seed)` draws four blocks at
random, non-overlapping, reachable positions and a feasible task relating two of them. Seeds are split
once for the whole course (`ttlib.config.SEED_RANGES`): training scenes come only from seeds below
1,000,000, and test and OOD scenes from disjoint ranges above it, so no test scene is ever trained on.
""")
code(r"""
print(config.SEED_RANGES)
world = World(image_hw=P.sim.image_hw)
scene, task = tasks.sample_episode_spec(seed=7)
world.reset(scene)
frame = world.render()
print(task, "->", tasks.regular_prompt(scene, task, world.camera))
for b in scene.blocks:
    print(f"  {b.name:<18} at {np.round(b.position, 3)}")
plt.figure(figsize=(4.5, 3)); plt.imshow(frame); plt.title(f"seed 7, {frame.shape}"); plt.axis("off");
""")
md(r"""
## 2 · The camera: from a 3D point to a pixel

The camera is a pinhole: a world point $X$ goes to camera coordinates with the extrinsics $[R\,|\,t]$,
then to the image with the intrinsics $K$:

$$\begin{pmatrix}u\\v\\w\end{pmatrix} = K\,(R X + t), \qquad (x, y) = (u/w,\; v/w).$$

The course frames the workspace tightly so that a 5 cm block spans at least 8 pixels at 64 x 96, enough
to tell a cube from a cylinder. Gesture points, later, are exactly such projections.

**Exercise 1.** Write `project(point, K, extrinsics)` for one point.
""")
code(r"""
def project(point, K, extrinsics):
    '''Pixel (x, y) of a 3D world point, given the 3x3 intrinsics K and 4x4 world->camera extrinsics.'''
    ### BEGIN SOLUTION
    cam = extrinsics @ np.append(np.asarray(point, float), 1.0)
    uvw = K @ cam[:3]
    return np.array([uvw[0] / uvw[2], uvw[1] / uvw[2]])
    ### END SOLUTION
""")
code(r"""
from ttlib import checks

cam = world.camera
cases = [(b.position, cam.intrinsics, cam.extrinsics) for b in scene.blocks]
checks.check(project, lambda p, K, E: np.array(cam.project(p)), cases, name="project", atol=1e-6)
""")
code(r"""
# The projected centres (crosses) sit on the rendered blocks; the segmentation mask says where each is.
rgb, seg = world.render_segmentation()
fig, axes = plt.subplots(1, 2, figsize=(9, 3))
axes[0].imshow(rgb)
for i, b in enumerate(scene.blocks):
    x, y = cam.project(b.position)
    axes[0].plot(x, y, "w+", ms=10, mew=2)
    ys, xs = np.nonzero(seg == world.block_ids[i])
    print(f"{b.name:<18} projected ({x:5.1f}, {y:5.1f})  mask centroid ({xs.mean():5.1f}, {ys.mean():5.1f})"
          f"  {xs.max() - xs.min() + 1} px wide")
axes[1].imshow(seg, cmap="tab10"); axes[1].set_title("segmentation")
for ax in axes: ax.axis("off")
""")
md(r"""
## 3 · Many scenes, in and out of distribution

In-distribution scenes have four blocks of random shapes and colours. **OOD** scenes, the paper's
stress test, hold four *identical* blocks: language can only tell them apart by where they are, which is
what gesture is for. Here OOD scenes come from the `ood_test` seed range.
""")
code(r"""
import textwrap
lo_ood = config.seed_range("ood_test")[0]
seeds = [0, 1, 2, 3, 4, 5, lo_ood, lo_ood + 1, lo_ood + 2]
fig, axes = plt.subplots(3, 3, figsize=(10, 5.2))
rows = []
for ax, seed in zip(axes.flat, seeds):
    scene_s, task_s = tasks.sample_episode_spec(seed)
    world.reset(scene_s)
    ax.imshow(world.render()); ax.axis("off")
    prompt = tasks.regular_prompt(scene_s, task_s, world.camera)
    ax.set_title(textwrap.fill(("OOD: " if scene_s.ood else "") + prompt, 40), fontsize=7)
    rows.append({"seed": seed, "OOD": scene_s.ood, "relation": task_s.relation,
                 "regular prompt": prompt, "deictic prompt": tasks.deictic_prompt(task_s)})
fig.tight_layout()
""")
md(r"""
## 4 · Tasks and prompts

Five relations, as the paper's: **in front of, behind, left of, right of** (near tasks) and **on top
of** (the stack task). Left and right are as a viewer of the camera image sees them; "in front of" is
nearer to the camera. Each task has a goal location for the picked block's centre (see the docstring of
`ttlib.sim.tasks`): for a near task, 2 block diameters from the reference block along the relation's
direction; for stacking, one diameter above the reference block.

Three kinds of prompt say the same task:
- **regular**: names both blocks, *"stack the magenta cylinder on top of the black cube"*;
- **deictic**: the verb + *"this to there"* (the paper's rule), ambiguous on purpose: gesture says which;
- **OOD**: the regular prompt with absolute adjectives, *"stack the right green cube on top of the left green cube"*.
""")
code(r"""
display(pd.DataFrame(rows))
print(tasks.RELATIONS)
""")
code(r"""
# Bad input is caught before anything is simulated.
for bad in [lambda: tasks.make_task(scene, "under", 0, 1),
            lambda: tasks.find_block(scene, "purple", "cube")]:
    try:
        bad()
    except ValueError as err:
        print("ValueError:", err)
""")
md(r"""
## 5 · A demonstration

The scripted expert acts through the paper's **7D action**: a delta end-effector pose in the
end-effector frame (3 translations, 3 rotations) and a gripper command in $[-1, 1]$, turned into joint
targets by inverse kinematics at a fixed control rate. It approaches the block, descends, closes, lifts,
carries, lowers, releases and retreats: an episode of roughly 75 to 100 steps, like the paper's.

While it works, the recorder notes the two **gesture points** a person would click: the picked block's
pixel at the grasp frame ("this") and the placement pixel at the release frame ("there").
""")
code(r"""
ep, failure = run_expert_episode(world, seed=7)
print("steps:", len(ep), "| failure:", failure, "| success:", ep.success)
print("prompt:", ep.prompt, "| deictic:", ep.deictic_prompt)
print("gesture:", ep.gesture)
g = ep.gesture
points = {g["pick_frame"]: [(*g["pick_px"], "red")], g["place_frame"]: [(*g["place_px"], "lime")]}
idx = sorted(set(np.linspace(0, len(ep) - 1, 6).round().astype(int)) | set(points))
filmstrip(ep.frames, indices=idx, points=points,
          titles=[f"t={i}" + (" grasp" if i == g["pick_frame"] else " release" if i == g["place_frame"] else "")
                  for i in idx]);
""")
code(r"""
# Actions over time: the translation part, and the gripper command (+1 open, -1 closed).
fig, ax = plt.subplots(1, 2, figsize=(10, 2.6))
ax[0].plot(ep.actions[:, :3]); ax[0].legend(["dx", "dy", "dz"]); ax[0].set_title("delta position (EE frame)")
ax[1].plot(ep.actions[:, 6]); ax[1].set_title("gripper command"); ax[1].set_xlabel("step");
""")
md(r"""
The recorder writes such episodes to a folder, in parallel, resumably and byte-deterministically:

```
python -m ttlib data record --episodes 200 --seeds 0:400 --out runs/data/train --workers 2
```

The course ships a few dozen in `data_samples/episodes`; every later notebook loads them with
`ttlib.data.episodes`.
""")
code(r"""
sample = episodes.load_folder(episodes.sample_episodes_dir())
print(len(sample), "sample episodes;", sum(e.ood for e in sample), "OOD;",
      "lengths", min(map(len, sample)), "to", max(map(len, sample)))
display(video_html(sample[0].frames, fps=10, caption=sample[0].prompt))
""")
md(r"""
## 6 · Did it work? The paper's success metrics

The paper scores a rollout with scripted rules on the picked block's trajectory $p_t = (x_t, y_t, z_t)$,
with block diameter $D = 5$ cm:

- **pick**: lifted, $z_t - z_0 > D$, for **more than 5** timesteps (exactly 5 is not a pick; 6 is);
- **place**, at some timestep $t$, with planar distance $d^{xy}_t = \lVert (x_t, y_t) - (g_x, g_y)\rVert$
  and vertical distance $d^z_t = |z_t - g_z|$ to the goal $g$:
  - near tasks: $d^{xy}_t \le 3D$ and $d^z_t \le D/2$,
  - stack task: $d^{xy}_t \le D$ and $d^z_t \le D/2$;
- **overall success**: pick and place (Table 3's "Place" column).

**Exercise 2.** Write `place_success(traj, goal, kind)`: `traj` is a (T, 3) array, `goal` a 3-vector,
`kind` is `"near"` or `"stack"`.
""")
code(r"""
D = 0.05

def place_success(traj, goal, kind):
    '''True if at some timestep the block is within the place tolerance of the goal.'''
    ### BEGIN SOLUTION
    traj, goal = np.asarray(traj, float), np.asarray(goal, float)
    planar = np.linalg.norm(traj[:, :2] - goal[:2], axis=1)
    vertical = np.abs(traj[:, 2] - goal[2])
    tol = 3 * D if kind == "near" else D
    return bool(np.any((planar <= tol) & (vertical <= D / 2)))
    ### END SOLUTION
""")
code(r"""
goal = np.array([0.5, 0.0, 0.025])
def at(dx, dz):  # a two-step trajectory: far away, then offset (dx, 0, dz) from the goal
    return np.array([[0.2, 0.3, 0.025], goal + [dx, 0.0, dz]])
cases = [(at(0.149, 0.0), goal, "near"), (at(0.151, 0.0), goal, "near"),
         (at(0.049, 0.0), goal, "stack"), (at(0.051, 0.0), goal, "stack"),
         (at(0.0, 0.0249), goal, "stack"), (at(0.0, 0.0251), goal, "near"),
         (ep.block_poses[:, ep.task["pick"], :3], np.array(ep.goal), "stack" if ep.task["relation"] == "on_top_of" else "near")]
checks.check(place_success, metrics.place_success, cases, name="place_success")
""")
code(r"""
# The demo's picked block against the rules: height above its start, and distance to the goal.
traj = ep.block_poses[:, ep.task["pick"], :3]
planar, vertical = metrics.goal_distances(traj, ep.goal)
kind = "stack" if ep.task["relation"] == "on_top_of" else "near"
fig, ax = plt.subplots(1, 2, figsize=(10, 2.8))
ax[0].plot(traj[:, 2] - traj[0, 2]); ax[0].axhline(D, color="r", ls="--", label="one diameter")
ax[0].set_title(f"lift: {metrics.lifted_steps(traj)} steps above D"); ax[0].legend()
ax[1].plot(planar, label="planar"); ax[1].plot(vertical, label="vertical")
ax[1].axhline(3 * D if kind == "near" else D, color="C0", ls="--"); ax[1].axhline(D / 2, color="C1", ls="--")
ax[1].set_title(f"distance to goal ({kind})"); ax[1].legend(); ax[1].set_xlabel("step")
print(metrics.success(traj, ep.goal, kind))
""")
code(r"""
# The edge the paper draws: lifted for exactly 5 steps is not a pick, 6 is.
def lifted_for(n):
    z = np.r_[np.zeros(3), np.full(n, 0.06), np.zeros(3)] + 0.025
    return np.c_[np.zeros_like(z), np.zeros_like(z), z]
print({n: metrics.pick_success(lifted_for(n)) for n in (5, 6)})
assert not metrics.pick_success(lifted_for(5)) and metrics.pick_success(lifted_for(6))
""")
md(r"""
## 7 · How good is the expert?

`python -m ttlib bench sim` runs the expert on held-out scenes, in distribution and OOD, and reports the
paper's pick and place rates and the recording speed. Here a few scenes, to see it work:
""")
code(r"""
n = 3 if P.name == "ci" else 10
test0 = config.seed_range("test")[0]
res = []
for seed in range(test0, test0 + n):
    for ood in (False, True):
        e, why = run_expert_episode(world, seed=seed, ood=ood, render=False)
        res.append({"seed": seed, "OOD": ood, "steps": len(e), **e.success, "failure": why})
df = pd.DataFrame(res)
display(df)
print(df.groupby("OOD")[["pick", "success"]].mean())
world.close()
""")
md(r"""
## What you built

A world that produces the paper's demonstrations, with everything later stages need recorded once:
frames, actions, poses, prompts, the task and the gesture points. Next, notebook 01 builds the engine of
the video model: EDM diffusion.
""")
write("solutions/00_tabletop_world.ipynb", C)
