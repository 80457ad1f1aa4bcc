"""The scripted expert and the action interface, on a handful of seeds."""
import numpy as np
import pytest

from ttlib import config
from ttlib.sim import robot
from ttlib.sim.demo import run_expert_episode
from ttlib.sim.expert import grasp_yaw
from ttlib.sim.scene import make_scene
from ttlib.sim.tasks import Task, make_task
from ttlib.sim.transforms import euler_to_quat, quat_to_euler
from ttlib.sim.world import World

OOD0 = config.seed_range("ood_test")[0]


@pytest.fixture(scope="module")
def world():
    w = World()
    yield w
    w.close()


@pytest.mark.parametrize("seed", [0, 1, 2, OOD0, OOD0 + 1])
def test_expert_succeeds_and_records_a_consistent_episode(world, seed):
    ep, failure = run_expert_episode(world, seed)
    assert failure is None, failure
    assert ep.success == {"pick": True, "place": True, "success": True}
    assert ep.ood == (seed >= OOD0)
    assert 50 <= len(ep) <= 130
    assert ep.frames.shape == (len(ep), 64, 96, 3) and ep.frames.dtype == np.uint8
    assert np.all(np.abs(ep.actions) <= robot.ACTION_HIGH + 1e-6)
    np.testing.assert_array_equal(ep.gripper, ep.actions[:, 6])
    g = ep.gesture
    assert 0 < g["pick_frame"] < g["place_frame"] < len(ep)
    assert ep.gripper[g["pick_frame"]] < 0 <= ep.gripper[g["pick_frame"] - 1]
    assert ep.gripper[g["place_frame"]] > 0 > ep.gripper[g["place_frame"] - 1]
    pick = ep.task["pick"]
    start_px = world.camera.project(ep.scene["blocks"][pick]["position"])
    assert np.hypot(*np.subtract(g["pick_px"], start_px)) < 3        # grasped where it stood
    goal_px = world.camera.project(ep.goal)
    assert np.hypot(*np.subtract(g["place_px"], goal_px)) < 8        # released near the goal
    assert ep.prompt.split()[0] in ("put", "stack") and ep.deictic_prompt.endswith("this to there")


def test_expert_grasps_a_rotated_cube_and_a_cylinder(world):
    sc = make_scene([("red", "cube", (0.46, -0.10), 0.6), ("blue", "cylinder", (0.46, 0.10)),
                     ("grey", "cube", (0.56, -0.02), -0.3), ("black", "cylinder", (0.58, 0.13))])
    for task in (make_task(sc, "on_top_of", 0, 3), make_task(sc, "in_front_of", 1, 2)):
        ep, failure = run_expert_episode(world, 0, scene=sc, task=task)
        assert failure is None, (task, failure)


def test_infeasible_task_raises_before_simulating(world):
    sc = make_scene([("red", "cube", (0.45, -0.12)), ("blue", "cube", (0.45, 0.12)),
                     ("green", "cube", (0.60, -0.12)), ("yellow", "cube", (0.60, 0.12))])
    world.scene = None
    with pytest.raises(ValueError, match="infeasible"):
        run_expert_episode(world, 0, scene=sc, task=Task("left_of", 3, 0))
    assert world.scene is None                         # nothing was built


def test_grasp_yaw_is_the_cube_yaw_modulo_90_degrees():
    for yaw in (-0.7, -0.2, 0.0, 0.5, 1.2, 2.0):
        g = grasp_yaw(euler_to_quat((0, 0, yaw)), "cube")
        assert abs(g) <= np.pi / 4 + 1e-9
        assert np.isclose(np.cos(4 * (g - yaw)), 1.0)
    assert grasp_yaw(euler_to_quat((0, 0, 0.9)), "cylinder") == 0.0


def test_actions_are_deltas_in_the_end_effector_frame_and_clipped(world):
    world.reset(make_scene([("red", "cube", (0.45, -0.12)), ("blue", "cube", (0.45, 0.12)),
                            ("green", "cube", (0.60, -0.12)), ("yellow", "cube", (0.60, 0.12))]))
    p0 = world.ee_pose()
    # the gripper points down: +z in its frame is world -z
    for _ in range(3):
        world.step([0, 0, 0.02, 0, 0, 0, 1])
    assert p0[2] - world.ee_pose()[2] == pytest.approx(0.06, abs=0.006)
    z = world.ee_pose()[2]
    world.step([0, 0, -1.0, 0, 0, 0, 1])               # clipped to 3 cm up
    assert world.ee_pose()[2] - z == pytest.approx(robot.MAX_TRANSLATION, abs=0.004)
    yaw = quat_to_euler(world.ee_pose()[3:])[2]
    world.step([0, 0, 0, 0, 0, 0.2, 1])
    assert abs(quat_to_euler(world.ee_pose()[3:])[2] - yaw) == pytest.approx(0.2, abs=0.03)
    world.step([0, 0, 0, 0, 0, 0, -1])                 # close
    assert world.finger_width() < 0.01
    world.step([0, 0, 0, 0, 0, 0, 1])                  # open
    assert world.finger_width() > 0.07
    with pytest.raises(ValueError):
        world.step([0, 0, 0])
    with pytest.raises(ValueError):
        robot.clip_action([np.nan] * 7)
