"""The "put this there" widget of notebook 07: click "this" and "there" on the first frame, imagine,
execute.

The first frame is shown ``scale`` times larger. The first click sets "this" (red), the second
"there" (green), a third click starts over with a new "this". Every click goes through
:func:`click_to_pixel`, a pure function of what the browser reports (ipyevents' ``relativeX`` /
``relativeY`` and the image's displayed ``boundingRectWidth`` / ``Height``), so a click lands on the
frame pixel under the pointer whatever size the image is shown at.

The buttons call the pipeline of :mod:`ttlib.demo` and nothing else, and so can code: ``app.click(x,
y)``, ``app.set_points(this, there)``, ``app.imagine()``, ``app.execute()``, ``app.new_scene(seed,
ood)`` do what the buttons do, with points given in frame pixels (that is how the notebook runs
headless). Bad input (a click outside the image, "Imagine" with fewer than two points, an empty
prompt, a bad seed, a missing checkpoint) is answered in the status line; the scene and the clicks
already made stay as they were.

CSS classes name the parts for a browser test: ``tt-frame`` (the image), ``tt-points`` (the points'
readout), ``tt-status``, ``tt-plan`` and ``tt-rollout`` (the players).
"""
from __future__ import annotations

import html
import math

import numpy as np

from ttlib import demo


# -- pure parts -----------------------------------------------------------------------------------
def click_to_pixel(rel_x, rel_y, shown_w, shown_h, image_hw=(64, 96)) -> tuple[int, int]:
    """The frame pixel ``(x, y)`` (column, row) under a click at ``(rel_x, rel_y)`` on the image,
    measured from its top-left corner, when it is shown ``shown_w`` x ``shown_h`` (CSS pixels).

    Pixel x covers [x, x + 1) * shown_w / W of the shown image. A click on the right or bottom
    edge itself (browsers round positions to whole CSS pixels) belongs to the last pixel; one
    outside the image is a DemoError."""
    h, w = (int(v) for v in image_hw)
    try:
        rx, ry, sw, sh = (float(v) for v in (rel_x, rel_y, shown_w, shown_h))
    except (TypeError, ValueError):
        raise demo.DemoError(f"a click needs numbers (relativeX, relativeY, boundingRectWidth, "
                             f"boundingRectHeight), got {(rel_x, rel_y, shown_w, shown_h)!r}") from None
    if not all(math.isfinite(v) for v in (rx, ry, sw, sh)) or sw <= 0 or sh <= 0:
        raise demo.DemoError(f"the image must be shown at a positive size, got {sw:g} x {sh:g} "
                             f"(click at ({rx:g}, {ry:g}))")
    if not (0 <= rx <= sw and 0 <= ry <= sh):
        raise demo.DemoError(f"the click at ({rx:g}, {ry:g}) is outside the image (shown {sw:g} x {sh:g}): "
                             f"click on the frame")
    return min(int(rx * w / sw), w - 1), min(int(ry * h / sh), h - 1)


class PointPicker:
    """The clicks' state: "this", then "there"; a third click starts over with a new "this"."""

    def __init__(self):
        self.points: list = []

    def click(self, point) -> str:
        """Add a click; returns which point it set ("this" or "there")."""
        if len(self.points) >= 2:
            self.points = []
        self.points.append(tuple(point))
        return "this" if len(self.points) == 1 else "there"

    def set(self, this, there) -> None:
        self.points = [tuple(this), tuple(there)]

    def reset(self) -> None:
        self.points = []

    @property
    def this(self):
        return self.points[0] if self.points else None

    @property
    def there(self):
        return self.points[1] if len(self.points) > 1 else None

    def readout(self) -> str:
        """``this (40, 30) · there (12, 41)``, with what to click next for a point not set."""
        fmt = lambda p: f"({p[0]:g}, {p[1]:g})"
        this = f"this {fmt(self.this)}" if self.this else "this: click the block to move"
        there = (f"there {fmt(self.there)}" if self.there else
                 "there: click where it goes" if self.this else "there: -")
        return f"{this} · {there}"


# -- the widget -----------------------------------------------------------------------------------
class DemoApp:
    """The notebook's demo: ``display(DemoApp(seed=2000001))`` (see the module docstring).

    ``model``: "VLG" or "VL" (None: V+L+G where its checkpoint exists, else V+L with a notice).
    ``scale``: how much larger the first frame is shown (6: 576 x 384 CSS pixels).
    """

    def __init__(self, seed=None, ood: bool = False, model: str | None = None, scale: int = 6):
        import ipyevents
        import ipywidgets as W

        from ttlib import config

        self.scale = int(scale)
        self.hw = demo.image_hw()
        self.picker = PointPicker()
        self.scene: demo.DemoScene | None = None
        self.imagined: demo.Imagined | None = None
        self.executed: demo.Executed | None = None
        self.verdict: dict | None = None          # the judge's on the last plan
        self.max_steps: int | None = None         # a rollout's length (None: the profile's)
        self.last_message, self.last_error = "", None
        self.world = demo.make_world()
        choice, notice = demo.choose_model(model)

        h, w = self.hw
        self.image = W.Image(format="png", layout=W.Layout(width=f"{w * self.scale}px",
                                                           height=f"{h * self.scale}px"))
        self.image.add_class("tt-frame")
        self.events = ipyevents.Event(source=self.image, watched_events=["click"],
                                      prevent_default_action=True)
        self.events.on_dom_event(self._on_click)
        self.readout = W.HTML()
        self.readout.add_class("tt-points")
        self.status = W.HTML()
        self.status.add_class("tt-status")
        self.prompt = W.Text(description="prompt", layout=W.Layout(width=f"{w * self.scale}px"))
        self.model = W.ToggleButtons(options=[("V+L+G", "VLG"), ("V+L", "VL")], value=choice,
                                     description="model", style={"button_width": "70px"})
        self.model.observe(self._on_model, names="value")
        self.reset_button = W.Button(description="Reset points", icon="undo")
        self.imagine_button = W.Button(description="Imagine", button_style="primary", icon="magic")
        self.execute_button = W.Button(description="Execute", button_style="success", icon="play")
        self.scene_button = W.Button(description="New scene", icon="refresh")
        self.reset_button.on_click(lambda _: self.reset())
        self.imagine_button.on_click(lambda _: self.imagine())
        self.execute_button.on_click(lambda _: self.execute())
        self.scene_button.on_click(lambda _: self.new_scene(self.seed_box.value, self.ood_toggle.value))
        lo = config.SEED_RANGES["test"][0]
        self.seed_box = W.IntText(value=int(seed) if seed is not None else lo, description="seed",
                                  layout=W.Layout(width="190px"))
        self.ood_toggle = W.ToggleButtons(options=[("in distribution", False), ("OOD", True)],
                                          value=bool(ood), style={"button_width": "110px"})
        self.progress = W.Output()
        self.plan_view = W.HTML()
        self.plan_view.add_class("tt-plan")
        self.rollout_view = W.HTML()
        self.rollout_view.add_class("tt-rollout")
        self.scene_info = W.HTML()
        self.widget = W.VBox([
            self.scene_info, self.image, self.readout, self.prompt, self.model,
            W.HBox([self.reset_button, self.imagine_button, self.execute_button]),
            W.HBox([self.scene_button, self.ood_toggle, self.seed_box]),
            self.status, self.progress, W.HBox([self.plan_view, self.rollout_view])])
        self.new_scene(self.seed_box.value, bool(ood))
        demo.load_video_model(choice)         # now, so that the first Imagine is only the sampling
        demo.diva_policy(choice)
        if notice:
            self._say(notice)

    def _ipython_display_(self):
        from IPython.display import display

        display(self.widget)

    # -- what the buttons do, callable from code --------------------------------------------------
    def new_scene(self, seed=None, ood: bool | None = None) -> demo.DemoScene | None:
        """Show the scene of ``seed`` (default: the seed box's), OOD as ``ood`` says (None: by the
        seed's range; the button passes the toggle's choice); the points and the plan are cleared.
        The seed box moves on by one, so that "New scene" shows the next one."""
        try:
            scene = demo.new_scene(self.seed_box.value if seed is None else seed, ood, self.world)
        except demo.DemoError as e:
            return self._say(str(e), error=True)
        self.scene = scene
        self.picker.reset()
        self._clear_plan()
        self.prompt.value = demo.default_prompt(scene, self.model.value)
        self.seed_box.value = scene.seed + 1
        self.ood_toggle.value = scene.ood
        where = "OOD" if scene.ood else "in distribution"
        held = "" if scene.held_out else f" (a {scene.split} seed: not held out)"
        self.scene_info.value = (f"<b>scene {scene.seed}</b>, {where}{held}. Its own task: "
                                 f"<i>{html.escape(scene.prompt)}</i>")
        self._draw()
        self._say("click the block to move ('this'), then where it goes ('there')")
        return scene

    def click(self, x, y) -> str | None:
        """A click on frame pixel (x, y): sets "this", then "there"; a third starts over."""
        try:
            p = demo.check_point((x, y), "the click", self.hw)
        except demo.DemoError as e:
            return self._say(str(e), error=True)
        which = self.picker.click(p)
        if which == "this":
            self._clear_plan()              # a new pair of points: the old plan no longer matches
        self._draw()
        self._say(f"'{which}' set at ({p[0]:g}, {p[1]:g})" +
                  ("; now click where it goes" if which == "this" else "; press Imagine"))
        return which

    def set_points(self, this, there) -> None:
        """Both points at once (frame pixels), as two clicks would set them."""
        try:
            points = demo.check_points((this, there), self.hw)
        except demo.DemoError as e:
            return self._say(str(e), error=True)
        self.picker.set(*points)
        self._clear_plan()
        self._draw()
        self._say("points set; press Imagine")

    def reset(self) -> None:
        """Clear the points (and the plan made for them)."""
        self.picker.reset()
        self._clear_plan()
        self._draw()
        self._say("points cleared: click the block to move ('this')")

    def imagine(self) -> demo.Imagined | None:
        """Imagine the plan for the prompt and the two points, and play it."""
        try:
            points = demo.check_points(self.picker.points, self.hw)
            prompt = demo.check_prompt(self.prompt.value)
            choice = demo.check_model(self.model.value)
        except demo.DemoError as e:
            return self._say(str(e), error=True)
        self._say(f"imagining with {demo.MODEL_NAMES[choice]} ({demo.sampler_steps()} sampler steps) ...")
        self.progress.clear_output()
        try:
            with self.progress:
                im = demo.imagine(self.scene.first_frame, prompt, points, choice, seed=self.scene.seed,
                                  progress=True)
        except demo.DemoError as e:
            return self._say(str(e), error=True)
        finally:
            self.progress.clear_output()
        self.imagined, self.executed = im, None
        verdict = demo.judge_plan(self.scene, im.plan, points)
        self.verdict = verdict
        word = {True: "aligned", False: "not aligned", None: "not judged"}[verdict["aligned"]]
        self.plan_view.value = self._player(im.plan, f"plan ({demo.MODEL_NAMES[choice]}, {im.seconds:.1f} s): "
                                                     f"{word}", fps=4)
        self.rollout_view.value = ""
        seen = "" if choice == "VLG" else " (V+L does not see the points: it follows the words)"
        self._say(f"plan in {im.seconds:.1f} s{seen}; the judge: {word} ({verdict['reason']}). "
                  f"Press Execute to let DiVA act on it")
        return im

    def execute(self) -> demo.Executed | None:
        """DiVA acts on the plan in pybullet; the rollout plays beside the plan, with the verdict."""
        if self.imagined is None:
            return self._say("no plan yet: set two points and press Imagine first", error=True)
        self._say("DiVA is acting on the plan in pybullet ...")
        try:
            ex = demo.execute(self.scene, self.imagined.plan, self.imagined.points, self.world, self.max_steps,
                              model=self.imagined.model)
        except demo.DemoError as e:
            return self._say(str(e), error=True)
        self.executed = ex
        if ex.success is None:
            verdict = ex.reason
        else:
            verdict = f"{'success' if ex.success else 'failure'}: pick {ex.pick}, place {ex.place} ({ex.reason})"
        self.rollout_view.value = self._player(ex.frames[::2], f"DiVA, {ex.steps} steps: {verdict}", fps=10)
        self._say(f"executed in {ex.seconds:.1f} s: {verdict}")
        return ex

    # -- drawing ----------------------------------------------------------------------------------
    def _clear_plan(self) -> None:
        self.imagined = self.executed = self.verdict = None
        self.plan_view.value = self.rollout_view.value = ""

    def _draw(self) -> None:
        pts = [self.picker.this, self.picker.there]
        self.image.value = demo.png_bytes(demo.draw_points(self.scene.first_frame, pts, self.scale))
        self.readout.value = f"<span style='font-family:monospace'>{html.escape(self.picker.readout())}</span>"

    def _player(self, frames, caption: str, fps: float) -> str:
        from ttlib.widgets.video import video_html

        return video_html(np.asarray(frames), fps=fps, scale=4, caption=html.escape(caption)).data

    def _say(self, text: str, error: bool = False) -> None:
        colour = "#b00020" if error else "#333"
        self.status.value = f"<span style='color:{colour}'>{'error: ' if error else ''}{html.escape(text)}</span>"
        self.last_message = text
        self.last_error = text if error else None

    # -- events -----------------------------------------------------------------------------------
    def _on_click(self, event: dict) -> None:
        try:
            x, y = click_to_pixel(event["relativeX"], event["relativeY"], event["boundingRectWidth"],
                                  event["boundingRectHeight"], self.hw)
        except (demo.DemoError, KeyError) as e:
            return self._say(str(e), error=True)
        self.click(x, y)

    def _on_model(self, change) -> None:
        if self.scene is not None and self.prompt.value == demo.default_prompt(self.scene, change["old"]):
            self.prompt.value = demo.default_prompt(self.scene, change["new"])
        if change["new"] == "VLG" and not demo.model_available("VLG"):
            try:
                demo.check_model("VLG")
            except demo.DemoError as e:
                self._say(str(e), error=True)

    def close(self) -> None:
        """Close the simulator and the widgets."""
        self.world.close()
        self.widget.close()
