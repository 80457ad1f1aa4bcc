"""ttlib.sim: the pybullet tabletop world of the course.

One idea per module:

* ``scene``: blocks (cubes and cylinders, 8 colours, 5 cm), layouts sampled from a seed, OOD scenes;
* ``camera``: the fixed 64 x 96 camera, its intrinsics / extrinsics, ``project(point) -> (x, y)``;
* ``robot``: the Panda (cheap visuals), the 7D action interface, IK on link 11;
* ``world``: one private DIRECT pybullet client: table, robot, blocks; ``step`` and ``render``;
* ``tasks``: relations, goal locations, regular / deictic / OOD prompts, feasibility checks;
* ``expert``: the scripted demonstrator;
* ``metrics``: the paper's pick / place / overall success rules (pure NumPy);
* ``demo``: one recorded demonstration; ``recorder``: many, in parallel, into an episode folder.

Importing this package imports no simulator; the modules that need pybullet import it themselves.
"""
