"""Scenes, tasks, goals and prompts: pure data, checked before anything is simulated."""
import numpy as np
import pytest

from ttlib.sim import scene as S
from ttlib.sim import tasks as T
from ttlib.sim.camera import Camera

R = S.BLOCK_RADIUS


def four(colours=("red", "blue", "green", "yellow"), shapes=("cube", "cylinder", "cube", "cylinder"),
         xys=((0.45, -0.12), (0.45, 0.12), (0.60, -0.12), (0.60, 0.12))):
    return S.make_scene(list(zip(colours, shapes, xys)))


def test_unknown_colour_shape_relation_are_value_errors():
    with pytest.raises(ValueError, match="colour"):
        four(colours=("purple", "blue", "green", "yellow"))
    with pytest.raises(ValueError, match="shape"):
        four(shapes=("sphere", "cube", "cube", "cube"))
    sc = four()
    with pytest.raises(ValueError, match="relation"):
        T.make_task(sc, "under", 0, 1)
    with pytest.raises(ValueError, match="colour"):
        T.make_task(sc, "on_top_of", ("purple", "cube"), 1)
    with pytest.raises(ValueError, match="no red cylinder"):
        T.make_task(sc, "on_top_of", ("red", "cylinder"), 1)


def test_bad_layouts_are_value_errors():
    with pytest.raises(ValueError, match="apart"):
        four(xys=((0.45, -0.12), (0.47, -0.10), (0.60, -0.12), (0.60, 0.12)))
    with pytest.raises(ValueError, match="outside"):
        four(xys=((0.90, -0.12), (0.45, 0.12), (0.60, -0.12), (0.60, 0.12)))
    with pytest.raises(ValueError, match="identical|different"):
        four(colours=("red", "red", "green", "yellow"), shapes=("cube",) * 4)


def test_infeasible_tasks_are_value_errors():
    sc = four()
    with pytest.raises(ValueError, match="itself"):
        T.make_task(sc, "on_top_of", 0, 0)
    with pytest.raises(ValueError, match="outside"):        # left of the leftmost back block
        T.make_task(sc, "left_of", 3, 0)
    with pytest.raises(ValueError, match="already"):        # blue already 10 cm behind yellow
        T.make_task(sc, "behind", 1, 3)
    crowded = four(xys=((0.45, -0.05), (0.45, 0.15), (0.52, 0.07), (0.60, -0.12)))
    with pytest.raises(ValueError, match="no room"):        # the goal sits on the green cube
        T.make_task(crowded, "right_of", 3, 0)
    with pytest.raises(ValueError, match="not a block index"):
        T.check_task(sc, T.Task("on_top_of", 7, 1))


def test_goals_follow_the_camera_image():
    sc, cam = four(), Camera()
    ref = np.array(sc.blocks[0].position)
    goal = {r: T.goal_position(sc, T.Task(r, 3, 0), cam) for r in T.RELATIONS}
    px = {r: cam.project(g) for r, g in goal.items()}
    ref_px = cam.project(ref)
    assert px["right_of"][0] > ref_px[0] + 5 and px["left_of"][0] < ref_px[0] - 5
    assert px["in_front_of"][1] > ref_px[1] + 5 and px["behind"][1] < ref_px[1] - 5
    assert cam.depth_of(goal["in_front_of"]) < cam.depth_of(ref) < cam.depth_of(goal["behind"])
    for r in T.NEAR_RELATIONS:
        assert np.linalg.norm(goal[r][:2] - ref[:2]) == pytest.approx(T.NEAR_OFFSET)
        assert goal[r][2] == pytest.approx(R)
    np.testing.assert_allclose(goal["on_top_of"], ref + [0, 0, 2 * R])


def test_regular_and_deictic_prompts():
    sc = four(colours=("magenta", "blue", "red", "black"), shapes=("cylinder", "cylinder", "cube", "cube"))
    t = T.make_task(sc, "on_top_of", ("magenta", "cylinder"), ("black", "cube"))
    assert T.regular_prompt(sc, t) == "stack the magenta cylinder on top of the black cube"
    assert T.deictic_prompt(t) == "stack this to there"
    t = T.make_task(sc, "left_of", ("red", "cube"), ("blue", "cylinder"))
    assert T.regular_prompt(sc, t) == "put the red cube to the left of the blue cylinder"
    assert T.deictic_prompt(t) == "put this to there"
    assert set(T.DEICTIC_PROMPTS.values()) == {"put this to there", "stack this to there"}


def test_ood_prompts_single_out_blocks_by_image_position():
    xys = ((0.44, 0.0), (0.53, -0.14), (0.53, 0.14), (0.62, 0.02))   # back, left, right, front
    sc = S.make_scene([("green", "cube", xy) for xy in xys])
    assert sc.ood
    assert T.position_adjectives(sc) == {0: "back", 1: "left", 2: "right", 3: "front"}
    t = T.make_task(sc, "on_top_of", 2, 1)
    assert T.regular_prompt(sc, t) == "stack the right green cube on top of the left green cube"


def test_ood_blocks_without_a_clear_word_are_never_sampled():
    xys = ((0.45, -0.12), (0.45, 0.12), (0.60, -0.12), (0.60, 0.12))   # a square: no extremes
    sc = S.make_scene([("red", "cube", xy) for xy in xys])
    assert T.position_adjectives(sc) == {}
    assert T.sample_task(sc, np.random.default_rng(0)) is None
    with pytest.raises(ValueError, match="singled out"):
        T.block_phrase(sc, 0)


def test_seeds_name_scenes_and_ood_follows_the_seed_range():
    from ttlib import config

    a, b = T.sample_episode_spec(12), T.sample_episode_spec(12)
    assert a == b and not a[0].ood
    ood_seed = config.seed_range("ood_test")[0] + 5
    sc, task = T.sample_episode_spec(ood_seed)
    assert sc.ood and len({(blk.colour, blk.shape) for blk in sc.blocks}) == 1
    assert T.task_problem(sc, task) is None
    T.regular_prompt(sc, task)   # every block it names has its adjective


def test_seed_ranges_parse_and_can_be_held_to_one_split():
    from ttlib import config

    lo, hi = config.seed_range("val")
    assert config.parse_seeds(f"{lo}:{lo + 50}", within="val") == range(lo, lo + 50)
    assert config.parse_seeds("5:9") == range(5, 9)
    with pytest.raises(ValueError, match="val range"):
        config.parse_seeds(f"{hi - 10}:{hi + 10}", within="val")
    with pytest.raises(ValueError, match="greater"):
        config.parse_seeds("9:5")


def test_sampled_scenes_are_valid_and_varied():
    relations, pairs = set(), set()
    for seed in range(60):
        for ood in (False, True):
            sc, task = T.sample_episode_spec(seed, ood=ood)
            assert T.task_problem(sc, task) is None
            relations.add(task.relation)
            pos = sc.positions()
            assert np.all(pos[:, 2] == R)
            if not ood:
                assert len({(blk.colour, blk.shape) for blk in sc.blocks}) == 4
                pairs.update((blk.colour, blk.shape) for blk in sc.blocks)
    assert relations == set(T.RELATIONS)
    assert {c for c, _ in pairs} == set(S.COLOURS) and {s for _, s in pairs} == set(S.SHAPES)


def test_scene_round_trips_through_plain_data():
    sc, _ = T.sample_episode_spec(3)
    assert S.Scene.from_dict(sc.to_dict()) == sc


def test_twin_task_picks_the_block_of_the_picks_colour_and_the_other_shape():
    """The colour-twin counterfactual: the same scene, the pick's colour twin picked, as close to the
    seed's own task as is feasible (the same relation and reference, or the roles swapped)."""
    cam = Camera((64, 96))
    found = swapped = none = 0
    for seed in range(100, 300):
        scene, first = T.sample_episode_spec(seed, camera=cam)
        scene2, twin = T.twin_task_spec(seed, camera=cam)
        assert scene2.to_dict() == scene.to_dict()
        mate = T.colour_twin(scene, first.pick)
        if twin is None:
            none += 1
            continue
        found += 1
        a, b = scene.blocks[first.pick], scene.blocks[twin.pick]
        assert twin.pick == mate and a.colour == b.colour and a.shape != b.shape
        assert T.task_problem(scene, twin, cam) is None                      # feasible
        p1, p2 = T.regular_prompt(scene, first, cam), T.regular_prompt(scene, twin, cam)
        assert p1 != p2
        if mate == first.place_ref and twin.place_ref == first.pick and twin.relation == first.relation:
            swapped += 1
        elif twin.relation == first.relation and twin.place_ref == first.place_ref:
            w1, w2 = p1.split(), p2.split()                                # only the shape word differs
            diffs = [i for i in range(len(w1)) if w1[i] != w2[i]]
            assert len(w1) == len(w2) and len(diffs) == 1 and {w1[diffs[0]], w2[diffs[0]]} == {a.shape, b.shape}
    assert found > 20 and none > found and swapped >= 1
    ood, _ = T.sample_episode_spec(100, ood=True, camera=cam)
    assert T.colour_twin(ood, 0) is None                      # four identical blocks: no twin to name


def test_second_task_keeps_the_scene_and_picks_another_block():
    """The video model's counterfactual data: same scene as the seed's demo, another block picked."""
    cam = Camera((64, 96))
    for seed in range(100, 110):
        scene, first = T.sample_episode_spec(seed, camera=cam)
        scene2, second = T.second_task_spec(seed, camera=cam)
        assert scene2.to_dict() == scene.to_dict()
        assert second is not None and second.pick != first.pick
        assert T.task_problem(scene, second, cam) is None          # feasible
    one = S.Scene.from_dict(scene.to_dict())
    assert T.sample_task(one, np.random.default_rng(0), cam, avoid_pick=0).pick != 0
