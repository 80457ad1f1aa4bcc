"""ttlib.demo: the "put this there" pipeline (scene, points, plan, DiVA) and `python -m ttlib demo`."""
import json

import numpy as np
import pytest
from PIL import Image

from ttlib import config, demo

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TEST_SEED = config.seed_range("test")[0] + 1
OOD_SEED = config.seed_range("ood_test")[0] + 1


@pytest.fixture(scope="module")
def world():
    w = demo.make_world()
    yield w
    w.close()


@pytest.fixture(scope="module")
def scene(world):
    return demo.new_scene(TEST_SEED, world=world)


@pytest.fixture(scope="module")
def plan(scene):
    """A V+L plan of the scene's own task, with 2 sampler steps (its content is not tested)."""
    return demo.imagine(scene.first_frame, scene.prompt, scene.points, "VL", steps=2)


@pytest.fixture
def no_vlg(monkeypatch, tmp_path):
    """As if the V+L+G checkpoint were missing (whether or not it has been shipped)."""
    real = demo.checkpoint_file
    monkeypatch.setattr(demo, "checkpoint_file",
                        lambda c: tmp_path / "missing.pt" if c == "VLG" else real(c))


# -- input checks -----------------------------------------------------------------------------------
def test_seeds_are_checked_and_ood_follows_the_range():
    assert demo.check_seed(TEST_SEED) == (TEST_SEED, False, "test")
    assert demo.check_seed(OOD_SEED) == (OOD_SEED, True, "ood_test")
    assert demo.check_seed(str(TEST_SEED), ood=True) == (TEST_SEED, True, "test")
    for bad in (5_000_000, -1):
        with pytest.raises(demo.DemoError, match="in no seed range.*2000000"):
            demo.check_seed(bad)
    with pytest.raises(demo.DemoError, match="whole number"):
        demo.check_seed("two")


def test_points_outside_the_frame_or_malformed_are_refused():
    assert demo.check_point((0, 0)) == (0.0, 0.0)
    assert demo.check_point((95, 63)) == (95.0, 63.0)
    for bad in ((96, 10), (10, 64), (-1, 3), (np.nan, 3)):
        with pytest.raises(demo.DemoError, match="outside|finite"):
            demo.check_point(bad)
    for bad in ("12", (1, 2, 3), None):
        with pytest.raises(demo.DemoError, match=r"\(x, y\) pair"):
            demo.check_point(bad)
    with pytest.raises(demo.DemoError, match="two points.*1 given"):
        demo.check_points([(3, 4)])
    with pytest.raises(demo.DemoError, match="two points.*0 given"):
        demo.check_points([])
    assert demo.parse_point("40, 30", "this") == (40.0, 30.0)
    with pytest.raises(demo.DemoError, match="X,Y"):
        demo.parse_point("40", "this")
    with pytest.raises(demo.DemoError, match="outside"):
        demo.parse_point("400,30", "this")


def test_empty_prompt_is_refused():
    for bad in ("", "   ", None):
        with pytest.raises(demo.DemoError, match="prompt is empty"):
            demo.check_prompt(bad)
    assert demo.check_prompt("  put this to there ") == "put this to there"


def test_model_choice_falls_back_to_vl_with_a_notice(no_vlg):
    with pytest.raises(demo.MissingCheckpoint, match="reproduce --stages train_vdm_VLG"):
        demo.check_model("VLG")
    with pytest.raises(demo.DemoError, match="VLG, VL"):
        demo.check_choice("VLGX")
    choice, notice = demo.choose_model(None)
    assert choice == "VL" and "train_vdm_VLG" in notice
    with pytest.raises(demo.MissingCheckpoint):
        demo.choose_model("VLG")


def test_model_choice_takes_vlg_once_its_checkpoint_exists(monkeypatch, tmp_path):
    ckpt = tmp_path / "checkpoint.pt"
    ckpt.write_bytes(b"")
    monkeypatch.setattr(demo, "checkpoint_file", lambda c: ckpt)
    assert demo.choose_model(None) == ("VLG", None)


# -- scenes and what the points ask -----------------------------------------------------------------
def test_new_scene_gives_the_frame_its_own_points_and_prompts(scene, world):
    assert scene.first_frame.shape == (64, 96, 3) and scene.first_frame.dtype == np.uint8
    assert not scene.ood and scene.held_out
    for x, y in scene.points:
        assert 0 <= x <= 95 and 0 <= y <= 63
    picked = scene.camera.project(scene.scene.positions()[scene.task.pick])
    assert np.hypot(*np.subtract(picked, scene.pick_px)) < 0.1
    assert scene.deictic_prompt in ("put this to there", "stack this to there")
    assert scene.scene.blocks[scene.task.pick].name in scene.prompt
    again = demo.new_scene(TEST_SEED, world=world)
    assert np.array_equal(again.first_frame, scene.first_frame)
    ood = demo.new_scene(OOD_SEED, world=world)
    assert ood.ood and len({b.colour for b in ood.scene.blocks}) == 1


def test_the_scenes_own_points_ask_for_its_own_task(scene):
    t = demo.target_of(scene, scene.points)
    assert t.own_task and t.task == scene.task and "own task" in t.words
    near = demo.target_of(scene, (np.add(scene.pick_px, 1), scene.place_px))
    assert near.own_task


def test_other_points_pick_the_block_under_this_and_stack_on_a_block_there(scene):
    centres = np.asarray(scene.camera.project(scene.scene.positions()))
    other = next(i for i in range(4) if i != scene.task.pick)
    third = next(i for i in range(4) if i not in (scene.task.pick, other))
    t = demo.target_of(scene, (centres[other], centres[third]))
    assert not t.own_task and t.task.pick == other
    assert t.task.kind == "stack" and t.task.place_ref == third
    table = (5.0, 60.0)                                      # a table corner, no block there
    assert all(np.hypot(*(c - table)) > 10 for c in centres)
    t = demo.target_of(scene, (centres[other], table))
    assert t.task.kind == "near" and np.allclose(scene.camera.project(t.goal), table, atol=1e-6)
    assert demo.target_of(scene, (table, centres[other])) is None


def test_table_point_is_where_the_camera_sees_the_pixel(scene):
    for px in ((10, 50), (48, 30), (90, 5)):
        p = demo.table_point(scene.camera, px, 0.025)
        assert abs(p[2] - 0.025) < 1e-9
        assert np.allclose(scene.camera.project(p), px, atol=1e-6)


# -- imagining and executing ------------------------------------------------------------------------
def test_imagine_gives_a_plan_that_starts_at_the_first_frame(scene, plan):
    assert plan.plan.shape == (8, 64, 96, 3) and plan.plan.dtype == np.uint8
    assert np.array_equal(plan.plan[0], scene.first_frame)
    assert plan.model == "VL" and plan.steps == 2 and plan.seconds > 0
    v = demo.judge_plan(scene, plan.plan, scene.points)
    assert v["aligned"] in (True, False) and v["reason"]


def test_imagine_checks_its_input_first(scene, no_vlg):
    with pytest.raises(demo.DemoError, match="1 given"):
        demo.imagine(scene.first_frame, "put this to there", [scene.pick_px], "VL")
    with pytest.raises(demo.DemoError, match="prompt is empty"):
        demo.imagine(scene.first_frame, " ", scene.points, "VL")
    with pytest.raises(demo.DemoError, match="64 x 96 x 3 uint8"):
        demo.imagine(scene.first_frame[:32], "put this to there", scene.points, "VL")
    with pytest.raises(demo.MissingCheckpoint, match="train_vdm_VLG"):
        demo.imagine(scene.first_frame, "put this to there", scene.points, "VLG")


def test_execute_runs_diva_on_the_plan_and_scores_the_block_under_this(scene, plan, world):
    ex = demo.execute(scene, plan.plan, world=world, max_steps=12)
    assert ex.frames.shape == (13, 64, 96, 3) and ex.steps == 12
    assert np.array_equal(ex.frames[0], scene.first_frame)
    assert ex.pick is False and ex.success is False and "within 12 steps" in ex.reason
    assert ex.trajectory.shape == (13, 3)
    ex = demo.execute(scene, plan.plan, ((5.0, 60.0), scene.place_px), world=world, max_steps=3)
    assert ex.pick is None and "no block" in ex.reason
    with pytest.raises(demo.DemoError, match="a plan is"):
        demo.execute(scene, plan.plan[:, :32], world=world)


def test_execute_is_the_benchmarks_loop_diva_on_the_experts_own_frames(scene, world):
    from ttlib.eval.rollout import chosen_yaw_control, make_runner, resolve_checkpoint, rollout_episode
    from ttlib.sim.demo import run_expert_episode

    ep, failure = run_expert_episode(world, scene.seed, scene=scene.scene, task=scene.task)
    assert failure is None
    ex = demo.execute(scene, np.asarray(ep.frames), world=world)
    # the demo acts with the video-vlg row's DiVA and yaw control; here on the expert's own frames
    same = make_runner("diva-oracle", resolve_checkpoint("video-vlg"),
                       yaw_control=chosen_yaw_control("video-vlg", "diva"))
    ref = rollout_episode(same, scene.seed, world=world, record_video=True)
    assert (ex.pick, ex.place, ex.steps, ex.reason) == (ref["pick"], ref["place"], ref["steps"], ref["reason"])
    assert np.array_equal(ex.frames, ref["frames"])


def test_draw_points_marks_this_red_and_there_green(scene):
    img = demo.draw_points(np.full((64, 96, 3), 128, np.uint8), [(10, 20), (70, 40)], scale=6)
    assert img.shape == (384, 576, 3)
    this, there = img[20 * 6 + 3, 10 * 6 + 3], img[40 * 6 + 3, 70 * 6 + 3]
    assert this[0] > 200 and this[1] < 60 and there[1] > 200 and there[0] < 60
    assert np.array_equal(demo.draw_points(scene.first_frame, [None, None], 1), scene.first_frame)


def test_demo_gif_puts_points_plan_and_rollout_side_by_side(scene, plan, tmp_path):
    rollout = np.stack([np.roll(scene.first_frame, t, axis=1) for t in range(21)])   # every frame new
    frames = demo.demo_frames(scene.first_frame, scene.points, plan.plan, rollout, scale=2, every=2, hold=3)
    assert frames.shape[0] == 11 + 3 and frames.shape[2] == 3 * 192 + 2 * 4
    path = tmp_path / "d.gif"
    demo.demo_gif(scene.first_frame, scene.points, plan.plan, rollout, path=path)
    with Image.open(path) as im:
        assert im.n_frames >= 11
    assert demo.demo_frames(scene.first_frame, scene.points, plan.plan).shape[0] == 8 + 8


# -- the command line ---------------------------------------------------------------------------------
@pytest.mark.parametrize("argv, words", [
    (["--this", "200,10", "--there", "5,5"], "outside the 96 x 64 frame"),
    (["--this", "20,10"], "give both --this"),
    (["--this", "20;10", "--there", "5,5"], "X,Y"),
    (["--seed", "5000000"], "in no seed range"),
    (["--prompt", "  "], "prompt is empty"),
    (["--model", "VLG"], "reproduce --stages train_vdm_VLG"),
])
def test_cli_bad_input_exits_2_with_a_clear_message(argv, words, capsys, no_vlg, tmp_path):
    assert demo.main(argv + ["--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and words in err
    assert not list(tmp_path.iterdir())


def test_cli_missing_diva_checkpoint_names_its_stage(monkeypatch, capsys, tmp_path):
    from ttlib.eval import rollout

    monkeypatch.setattr(rollout, "default_checkpoint", lambda kind, d=None: tmp_path / kind / "checkpoint.pt")
    demo._POLICY.clear()
    assert demo.main(["--model", "VL", "--out", str(tmp_path)]) == 2
    assert "train_diva" in capsys.readouterr().err


def test_cli_writes_the_gif_and_the_json(tmp_path, capsys, no_vlg):
    assert demo.main(["--seed", str(TEST_SEED), "--this", "40,30", "--there", "60,40",
                      "--prompt", "put the red cube behind the blue cube", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "no V+L+G checkpoint" in out and "does not see the points" in out
    rec = json.loads((tmp_path / f"demo_{TEST_SEED}_in.json").read_text())
    assert rec["model"] == "VL" and rec["prompt"] == "put the red cube behind the blue cube"
    assert rec["points"] == {"this": [40.0, 30.0], "there": [60.0, 40.0]}
    assert rec["plan"]["aligned"] in (True, False, None) and rec["plan"]["frames"] == 8
    assert set(rec["execution"]) == {"pick", "place", "success", "steps", "reason"}
    assert set(rec["seconds"]) == {"load_models", "new_scene", "imagine", "execute", "gif", "total"}
    assert set(rec["cpu_seconds"]) == {"imagine", "execute", "total"}
    with Image.open(tmp_path / f"demo_{TEST_SEED}_in.gif") as im:
        assert im.n_frames > 8
    assert str(tmp_path / f"demo_{TEST_SEED}_in.gif").endswith(rec["gif"])


def test_vlg_gets_the_points_as_its_gesture_and_vl_does_not(scene, monkeypatch):
    import ttlib.vdm

    calls = []
    monkeypatch.setattr(demo, "check_model", lambda choice: choice)
    monkeypatch.setattr(demo, "load_video_model", lambda choice: (f"net {choice}", "autoencoder"))
    monkeypatch.setattr(ttlib.vdm, "generate",
                        lambda frame, prompt, **kw: calls.append(kw) or np.repeat(frame[None], 8, 0))
    this, there = (40.0, 30.0), (60.0, 20.0)
    assert demo.imagine(scene.first_frame, "put this to there", (this, there), "VLG", steps=1).model == "VLG"
    demo.imagine(scene.first_frame, "put this to there", (this, there), "VL", steps=1)
    assert calls[0]["gesture"] == (this, there) and calls[0]["model"] == "net VLG"
    assert "gesture" not in calls[1] and calls[1]["model"] == "net VL"


def test_the_demo_s_diva_turns_the_hand_as_its_model_s_benchmark_row(yaw_controls):
    yaw_controls({"video-vlg": "chunk", "video-vl": "head"})
    plan = np.zeros((8, *demo.image_hw(), 3), np.uint8)
    assert demo.plan_runner(plan, "VLG").yaw_control == "chunk"
    assert demo.plan_runner(plan, "VL").yaw_control == "head"
    with pytest.raises(ValueError):
        demo.plan_runner(plan, "VG")
