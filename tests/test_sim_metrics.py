"""The paper's success rules at their edges, on hand-made trajectories (no simulator)."""
import numpy as np
import pytest

from ttlib.sim import metrics

D = metrics.BLOCK_DIAMETER
Z0 = 0.0    # heights relative to the table's block-centre height, so edge values stay exact floats


def lift_traj(n_lifted, height=D + 1e-3, total=20):
    z = np.full(total, Z0)
    z[3:3 + n_lifted] = Z0 + height
    return np.c_[np.zeros(total), np.zeros(total), z]


def test_pick_needs_more_than_five_steps():
    assert not metrics.pick_success(lift_traj(5))
    assert metrics.pick_success(lift_traj(6))
    assert metrics.lifted_steps(lift_traj(6)) == 6


def test_pick_needs_strictly_more_than_one_diameter():
    assert not metrics.pick_success(lift_traj(10, height=D))          # exactly one diameter
    assert metrics.pick_success(lift_traj(10, height=D + 1e-6))


def test_pick_counts_steps_not_in_a_row():
    traj = lift_traj(0)
    traj[[2, 4, 6, 8, 10, 12], 2] = Z0 + 2 * D
    assert metrics.pick_success(traj)


def test_pick_is_relative_to_start_height():
    traj = lift_traj(10, height=D + 1e-3) + np.array([0, 0, D])   # starts on top of a block
    assert metrics.pick_success(traj)
    assert not metrics.pick_success(np.full((20, 3), 3 * D))      # high but never lifted


def at(planar, vertical, goal=(0.0, 0.0, 0.0)):
    g = np.asarray(goal)
    return np.array([[g[0] + 0.3, g[1], g[2]], [g[0] + planar, g[1], g[2] + vertical]]), g


@pytest.mark.parametrize("kind,planar_tol", [("near", metrics.NEAR_PLANAR),
                                             ("stack", metrics.STACK_PLANAR)])
def test_place_edges(kind, planar_tol):
    v = metrics.VERTICAL_TOL
    assert metrics.place_success(*at(planar_tol, v), kind)              # both on the edge
    assert metrics.place_success(*at(planar_tol, -v), kind)             # below counts the same
    assert not metrics.place_success(*at(planar_tol + 1e-6, 0.0), kind)
    assert not metrics.place_success(*at(0.0, v + 1e-6), kind)


def test_place_tolerances_are_the_papers():
    assert metrics.NEAR_PLANAR == pytest.approx(3 * 0.05)
    assert metrics.STACK_PLANAR == pytest.approx(0.05)
    assert metrics.VERTICAL_TOL == pytest.approx(0.025)
    traj, goal = at(2 * D, 0.0)                                        # 10 cm off
    assert metrics.place_success(traj, goal, "near") and not metrics.place_success(traj, goal, "stack")


def test_place_is_at_some_timestep_planar_and_vertical_together():
    goal = np.array([0.5, 0.0, Z0])
    traj = np.array([[0.5, 0.0, Z0 + 0.1],       # right above, too high
                     [0.9, 0.0, Z0]])            # right height, too far
    assert not metrics.place_success(traj, goal, "stack")


def test_overall_is_pick_and_place():
    goal = np.array([0.0, 0.0, Z0])
    lifted_away = lift_traj(8) + np.array([1.0, 0, 0])
    placed = np.r_[lifted_away, [[0.0, 0.0, Z0]]]
    assert metrics.success(placed, goal, "near") == {"pick": True, "place": True, "success": True}
    assert metrics.success(lifted_away, goal, "near")["success"] is False
    not_lifted = np.r_[lift_traj(2) + np.array([1.0, 0, 0]), [[0.0, 0.0, Z0]]]
    assert metrics.success(not_lifted, goal, "near") == {"pick": False, "place": True, "success": False}


def test_episode_success_reads_one_block_of_poses():
    poses = np.zeros((20, 4, 7))
    poses[:, :, 2] = Z0
    poses[:, 2, :3] = lift_traj(8)
    poses[-1, 2, :3] = [0.3, 0.0, Z0]
    assert metrics.episode_success(poses, 2, (0.3, 0.0, Z0), "stack")["success"]
    assert not metrics.episode_success(poses, 1, (0.3, 0.0, Z0), "stack")["pick"]


def test_bad_input():
    with pytest.raises(ValueError):
        metrics.place_success(np.zeros((3, 3)), (0, 0, 0), "nearby")
    with pytest.raises(ValueError):
        metrics.pick_success(np.zeros(5))
