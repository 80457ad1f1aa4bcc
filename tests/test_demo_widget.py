"""ttlib.widgets.clicker: the click mapping, the points' state, and the demo widget driven from code."""
import numpy as np
import pytest

from ttlib import config, demo
from ttlib.widgets.clicker import DemoApp, PointPicker, click_to_pixel

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TEST_SEED = config.seed_range("test")[0] + 2


# -- the click mapping ------------------------------------------------------------------------------
@pytest.mark.parametrize("shown", [(576, 384), (96, 64), (250, 166.7), (1000, 667), (300, 300)])
def test_a_click_on_a_pixel_maps_to_that_pixel_at_any_displayed_size(shown):
    w, h = shown
    for x in range(96):
        for y in (0, 17, 63):
            cx, cy = (x + 0.5) * w / 96, (y + 0.5) * h / 64          # the middle of pixel (x, y)
            assert click_to_pixel(cx, cy, w, h) == (x, y)
    # browsers report whole CSS pixels: a rounded position is never more than 1 frame pixel off
    rng = np.random.default_rng(0)
    for rx, ry in rng.uniform(0, 1, (200, 2)) * (w, h):
        x, y = click_to_pixel(round(rx), round(ry), w, h)
        assert abs(x + 0.5 - rx * 96 / w) <= 1 and abs(y + 0.5 - ry * 64 / h) <= 1


def test_clicks_on_the_edges_belong_to_the_last_pixel_and_outside_is_refused():
    assert click_to_pixel(0, 0, 576, 384) == (0, 0)
    assert click_to_pixel(576, 384, 576, 384) == (95, 63)
    assert click_to_pixel(575.9, 383.9, 576, 384) == (95, 63)
    for bad in ((-1, 10), (10, -0.5), (577, 10), (10, 385)):
        with pytest.raises(demo.DemoError, match="outside the image"):
            click_to_pixel(*bad, 576, 384)
    with pytest.raises(demo.DemoError, match="positive size"):
        click_to_pixel(10, 10, 0, 384)
    with pytest.raises(demo.DemoError, match="needs numbers"):
        click_to_pixel("left", 10, 576, 384)


def test_a_third_click_starts_over():
    p = PointPicker()
    assert p.readout() == "this: click the block to move · there: -"
    assert p.click((1, 2)) == "this" and p.readout() == "this (1, 2) · there: click where it goes"
    assert p.click((3, 4)) == "there" and p.points == [(1, 2), (3, 4)]
    assert p.readout() == "this (1, 2) · there (3, 4)"
    assert p.click((5, 6)) == "this" and p.points == [(5, 6)]
    p.reset()
    assert p.points == [] and p.this is None and p.there is None


# -- the widget, driven from code -------------------------------------------------------------------
@pytest.fixture(scope="module")
def app():
    a = DemoApp(seed=TEST_SEED, model="VL")
    a.max_steps = 10
    yield a
    a.close()


def click_event(x, y, shown=(576, 384)):
    """What ipyevents sends for a click in the middle of frame pixel (x, y)."""
    w, h = shown
    return {"type": "click", "relativeX": round((x + 0.5) * w / 96), "relativeY": round((y + 0.5) * h / 64),
            "boundingRectWidth": w, "boundingRectHeight": h}


def test_clicks_set_this_then_there_and_a_third_starts_over(app):
    app.reset()
    app._on_click(click_event(10, 20))
    assert app.picker.points == [(10.0, 20.0)] and "this (10, 20)" in app.readout.value
    app._on_click(click_event(70, 40, shown=(300, 200)))
    assert app.picker.points == [(10.0, 20.0), (70.0, 40.0)]
    assert "there (70, 40)" in app.readout.value
    app._on_click(click_event(33, 44))
    assert app.picker.points == [(33.0, 44.0)] and "there: click where it goes" in app.readout.value


def test_bad_input_is_answered_in_the_status_and_changes_nothing(app):
    app.reset()
    app._on_click(click_event(10, 20))
    scene = app.scene
    app._on_click({"relativeX": 700, "relativeY": 10, "boundingRectWidth": 576, "boundingRectHeight": 384})
    assert "outside the image" in app.last_error and app.picker.points == [(10.0, 20.0)]
    assert app.imagine() is None and "1 given" in app.last_error
    app._on_click(click_event(70, 40))
    app.prompt.value = "   "
    assert app.imagine() is None and "prompt is empty" in app.last_error
    assert app.new_scene(5_000_000) is None and "in no seed range" in app.last_error
    assert app.scene is scene and app.picker.points == [(10.0, 20.0), (70.0, 40.0)]
    assert app.execute() is None and "Imagine" in app.last_error


def test_vlg_without_its_checkpoint_is_answered_in_the_status(app, monkeypatch, tmp_path):
    real = demo.checkpoint_file
    monkeypatch.setattr(demo, "checkpoint_file", lambda c: tmp_path / "no.pt" if c == "VLG" else real(c))
    app.set_points(*app.scene.points)
    app.prompt.value = app.scene.prompt                            # V+L's default prompt
    app.model.value = "VLG"
    try:
        assert "train_vdm_VLG" in app.last_error
        assert app.prompt.value == app.scene.deictic_prompt           # the default prompt follows
        assert app.imagine() is None and "train_vdm_VLG" in app.last_error
        assert app.picker.points == [tuple(p) for p in app.scene.points]
    finally:
        app.model.value = "VL"
    assert app.prompt.value == app.scene.prompt


def test_imagine_and_execute_fill_the_players(app, monkeypatch):
    monkeypatch.setattr(demo, "sampler_steps", lambda: 2)
    app.new_scene(TEST_SEED)
    app.set_points(*app.scene.points)
    im = app.imagine()
    assert im is not None and im.plan.shape == (8, 64, 96, 3), app.last_message
    assert "<img" in app.plan_view.value and "the judge" in app.last_message
    assert app.verdict["aligned"] in (True, False)
    ex = app.execute()
    assert ex is not None and ex.steps == 10 and "<img" in app.rollout_view.value
    assert "pick False" in app.last_message
    app._on_click(click_event(50, 30))                  # a new pair of points: the plan is cleared
    assert app.imagined is None and app.plan_view.value == "" and app.rollout_view.value == ""


def test_new_scene_moves_the_seed_box_on_and_follows_the_toggle(app):
    app.new_scene(TEST_SEED, ood=True)
    assert app.scene.ood and app.ood_toggle.value is True and app.seed_box.value == TEST_SEED + 1
    app.scene_button.click()                               # the button: the box's seed, the toggle's kind
    assert app.scene.seed == TEST_SEED + 1 and app.scene.ood
    app.ood_toggle.value = False
    app.scene_button.click()
    assert app.scene.seed == TEST_SEED + 2 and not app.scene.ood and app.picker.points == []
