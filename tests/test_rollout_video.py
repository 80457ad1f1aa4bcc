"""Planning in the loop: video-vl / video-vg / video-vlg with tiny models, and the bad input the
issue lists (a plan of the wrong shape or length, a gesture for a method without one, a missing
checkpoint naming its reproduce stage, a simulator crash that ends one episode, not the run)."""
import json
import shutil

import numpy as np
import pytest
import torch

from ttlib import config
from ttlib.eval import rollout
from ttlib.eval.rollout import VideoPlanner, make_runner, rollout_episode, run_rollouts

TEST_SEED = config.seed_range("test")[0]
OOD_SEED = config.seed_range("ood_test")[0]

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def tiny_root(tmp_path_factory):
    """A checkpoints folder as data_samples/checkpoints holds it, every model barely trained (ci
    sizes): diva (and diva_plans), vdm_autoencoder, vdm_V, vdm_VL, and the gesture branches vdm_VG,
    vdm_VLG."""
    from ttlib.data.episodes import load_folder, sample_episodes_dir
    from ttlib.policy import train_policy
    from ttlib.reproduce import export_checkpoint
    from ttlib.vdm.controlnet import export_branch
    from ttlib.vdm.gesture_training import train_gesture_branch
    from ttlib.vdm.training import load_autoencoder, train_autoencoder_on, train_video_stage

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("checkpoints")
    runs = tmp_path_factory.mktemp("runs")
    eps = load_folder(sample_episodes_dir(), ood=False, limit=4)
    torch.manual_seed(0)
    _, r = train_autoencoder_on(eps, steps=2, run_dir=runs / "ae", progress=False, profile_name="ci")
    export_checkpoint(r.checkpoint, root / "vdm_autoencoder" / "checkpoint.pt")
    ae = load_autoencoder(root / "vdm_autoencoder" / "checkpoint.pt")
    for mode in ("V", "VL"):
        r1 = train_video_stage("stage1", eps, ae, mode=mode, run_dir=runs / mode, steps=1,
                               progress=False, profile_name="ci", cache_dir=None)
        export_checkpoint(r1.checkpoint, root / f"vdm_{mode}" / "checkpoint.pt")
    for name, base in (("vdm_VG", "vdm_V"), ("vdm_VLG", "vdm_VL")):
        res = train_gesture_branch(root / base / "checkpoint.pt", eps, ae, run_dir=runs / name, steps=1,
                                   progress=False, profile_name="ci", cache_dir=None)
        export_branch(res.checkpoint, root / name / "checkpoint.pt")
    res = train_policy("diva", sample_episodes_dir(), steps=2, run_dir=runs / "diva", profile_name="ci",
                       limit=2, progress=False)
    export_checkpoint(res.checkpoint, root / "diva" / "checkpoint.pt")
    # the video rows' DiVA (ttlib.eval.rollout.POLICY_CHECKPOINT): here the same barely trained one
    export_checkpoint(res.checkpoint, root / "diva_plans" / "checkpoint.pt")
    return root


@pytest.fixture(scope="module")
def world():
    w = rollout.make_world()
    yield w
    w.close()


class CountingPlanner(VideoPlanner):
    """A VideoPlanner (one sampler step) that records what each call was given."""

    def __init__(self, name, root):
        super().__init__(name, root, steps=1)
        self.calls = []

    def __call__(self, first_frame, prompt, gesture=None, seed=0):
        self.calls.append({"prompt": prompt, "gesture": gesture, "seed": seed})
        return super().__call__(first_frame, prompt, gesture, seed)


@pytest.mark.parametrize("method", ["video-vl", "video-vg", "video-vlg"])
def test_video_methods_plan_once_with_their_inputs_and_record_the_verdict(method, tiny_root, world):
    from ttlib.eval.alignment import intent_from_task, judge
    from ttlib.sim.tasks import deictic_prompt, regular_prompt, sample_episode_spec

    planner = CountingPlanner(rollout.VIDEO_MODEL[method], tiny_root)
    runner = make_runner(method, tiny_root / "diva" / "checkpoint.pt", planner=planner)
    assert runner.demo is None                       # no expert demonstration is run
    for seed, ood in ((TEST_SEED, False), (OOD_SEED, True)):
        res = rollout_episode(runner, seed, ood, max_steps=3, record_video=True, world=world)
        call = planner.calls[-1]
        scene, task = sample_episode_spec(seed, ood, world.camera)
        intent = intent_from_task(scene, task, world.camera)
        want_prompt = {"video-vl": regular_prompt(scene, task, world.camera), "video-vg": None,
                       "video-vlg": deictic_prompt(task)}[method]
        assert call["prompt"] == want_prompt and call["seed"] == seed
        if method == "video-vl":
            assert call["gesture"] is None
        else:
            assert np.allclose(call["gesture"], (intent.pick_px, intent.goal_px))
        assert res["steps"] == 3 and res["ood"] == ood and not res["sim_crash"]
        plan = res["plan"]
        assert plan.dtype == np.uint8 and plan.ndim == 4 and len(plan) >= 2
        assert np.array_equal(plan[0], res["frames"][0])         # the plan starts at the live frame
        assert res["plan_aligned"] == judge(plan, intent).aligned
        assert isinstance(res["plan_reason"], str) and res["plan_seconds"] > 0
        assert res["seconds"] >= res["plan_seconds"] + res["policy_seconds"]
    assert len(planner.calls) == 2                   # once per episode


def test_the_planner_loads_its_models_once_per_process(tiny_root):
    import pickle

    a = VideoPlanner("vdm_VLG", tiny_root)
    model, ae = a.load()
    b = pickle.loads(pickle.dumps(a))                # as a worker receives it
    assert b.load()[0] is model and b.load()[1] is ae


def test_bench_rows_carry_plans_aligned_seconds_per_plan_and_the_judge_split(tiny_root, tmp_path, capsys):
    """Through two spawned workers: the planner is pickled, each worker loads its models itself."""
    from ttlib.bench import rollouts as bench

    out = tmp_path / "r.json"
    rc = bench.main(["--methods", "video-vlg", "--episodes", "1", "--seeds", f"{TEST_SEED}:{TEST_SEED + 1}",
                     "--workers", "2", "--max-steps", "3", "--checkpoints", str(tiny_root), "--json", str(out)])
    assert rc == 0
    res = json.loads(out.read_text())
    row = res["rows"]["video-vlg"]
    assert row["in_distribution"]["episodes"] == 1 and row["ood"]["episodes"] == 1
    a = row["plans_aligned"]
    assert a["plans"] == 2 and 0.0 <= a["all"] <= 1.0
    assert a["all"] == pytest.approx((a["in_distribution"] + a["ood"]) / 2)
    assert row["seconds_per_plan"] > 0 and row["rollout_seconds_per_episode"] > 0
    for split in ("in_distribution", "ood"):
        j = row["plan_judge"][split]
        assert sum(j[k] for k in CELLS) == 1 and len(j["seeds"]["aligned_failed"]) == j["aligned_failed"]
        assert row[split]["place"] == j["aligned_succeeded"] + j["misaligned_succeeded"]
    assert res["video_checkpoints"]["video-vlg"][0].endswith("vdm_VLG/checkpoint.pt")
    assert "| Video (V.+Lang.+Gesture) + DiVA |" in capsys.readouterr().out


CELLS = ("aligned_failed", "aligned_succeeded", "misaligned_succeeded", "misaligned_failed")


def _episode(seed, ood, success, aligned, plan_s):
    return {"seed": seed, "ood": ood, "pick": success, "place": success, "success": success,
            "steps": 10, "reason": "succeeded at step 5" if success else "no success within 10 steps",
            "demo_failure": None, "seconds": 3.0 + (plan_s or 0.0), "demo_seconds": 0.0,
            "policy_seconds": 1.0, "plan_aligned": aligned, "plan_seconds": plan_s,
            "closest_approach_m": 0.0 if success else 0.2, "other_lift_m": 0.0,
            "trajectory": np.zeros((11, 3), np.float32), "relation": "left_of"}


def test_the_judge_split_counts_each_cell_and_methods_without_plans_get_none():
    from ttlib.bench.rollouts import method_row

    eps = [_episode(1, False, False, True, 2.0), _episode(2, False, True, True, 4.0),
           _episode(3, True, True, False, 3.0), _episode(4, True, False, False, 3.0)]
    row = method_row(eps, 1.0)
    assert row["plans_aligned"] == {"all": 0.5, "in_distribution": 1.0, "ood": 0.0, "plans": 4}
    assert row["seconds_per_plan"] == 3.0 and row["rollout_seconds_per_episode"] == 3.0
    ind, ood = row["plan_judge"]["in_distribution"], row["plan_judge"]["ood"]
    assert [ind[k] for k in CELLS] == [1, 1, 0, 0] and ind["seeds"]["aligned_failed"] == [1]
    assert [ood[k] for k in CELLS] == [0, 0, 1, 1] and ood["seeds"]["misaligned_succeeded"] == [3]
    none = method_row([_episode(5, False, True, None, None)], 1.0)
    assert none["plans_aligned"] is None and none["seconds_per_plan"] is None
    assert none["plan_judge"] == {"in_distribution": None, "ood": None}


# -- bad input ------------------------------------------------------------------------------------
def test_a_plan_of_the_wrong_shape_or_length_is_refused(tiny_root, world):
    diva = tiny_root / "diva" / "checkpoint.pt"
    one = make_runner("diva-plan", diva, plan_fn=lambda f, p, g: f[None])
    with pytest.raises(ValueError, match="at least 2 frames"):
        rollout_episode(one, TEST_SEED, False, max_steps=3, world=world)

    class Squashed(VideoPlanner):
        def __call__(self, first_frame, prompt, gesture=None, seed=0):
            return super().__call__(first_frame, prompt, gesture, seed)[:, ::2]

    bad = make_runner("video-vl", diva, planner=Squashed("vdm_VL", tiny_root, steps=1))
    with pytest.raises(ValueError, match=r"must return \(T, 64, 96, 3\) uint8"):
        rollout_episode(bad, TEST_SEED, False, max_steps=3, world=world)


def test_a_gesture_for_a_method_without_one_is_refused(tiny_root, world):
    frame = np.zeros((64, 96, 3), np.uint8)
    with pytest.raises(ValueError, match="vdm_VL has no gesture branch, so it takes no gesture"):
        VideoPlanner("vdm_VL", tiny_root)(frame, "put the red cube left of the blue cube", ((10, 10), (20, 20)))
    with pytest.raises(ValueError, match="vdm_VG is a gesture model"):
        VideoPlanner("vdm_VG", tiny_root)(frame, None)
    with pytest.raises(ValueError, match="two \\(x, y\\) pixels"):
        VideoPlanner("vdm_VLG", tiny_root)(frame, "put this to there", ((10, 10, 3), (20, 20)))
    diva = tiny_root / "diva" / "checkpoint.pt"
    with pytest.raises(ValueError, match="a planner is for the video methods"):
        make_runner("act-vl", diva, planner=VideoPlanner("vdm_VL", tiny_root))
    with pytest.raises(ValueError, match="'video-vl' plans with vdm_VL, not vdm_VLG"):
        make_runner("video-vl", diva, planner=VideoPlanner("vdm_VLG", tiny_root))


def test_a_missing_video_checkpoint_names_its_reproduce_stage(tiny_root, tmp_path, capsys):
    from ttlib.bench import rollouts as bench

    root = tmp_path / "checkpoints"
    shutil.copytree(tiny_root, root, ignore=shutil.ignore_patterns("vdm_VG"))
    with pytest.raises(FileNotFoundError, match="python -m ttlib reproduce --stages train_vdm_VG"):
        run_rollouts("video-vg", [TEST_SEED], checkpoint=root / "diva" / "checkpoint.pt",
                     checkpoints_dir=root, progress=False)
    assert bench.main(["--methods", "video-vl,video-vg", "--checkpoints", str(root)]) == 2
    err = capsys.readouterr().err
    assert str(root / "vdm_VG" / "checkpoint.pt") in err and "--stages train_vdm_VG" in err
    with pytest.raises(FileNotFoundError, match="--stages train_vdm_VLG"):
        VideoPlanner("vdm_VLG", tmp_path / "empty")


class CrashingWorld:
    """A world whose physics server goes away after `after` control steps (as a crashed server)."""

    def __init__(self, world, after):
        self.world, self.after, self.steps = world, after, 0

    def step(self, action):
        self.steps += 1
        if self.steps > self.after:
            self.world.p.disconnect(physicsClientId=self.world.client)
        return self.world.step(action)

    def __getattr__(self, name):
        return getattr(self.world, name)


def test_a_simulator_crash_fails_one_episode_and_the_run_goes_on(monkeypatch):
    made, real = [], rollout.make_world

    def make_world():
        made.append(real() if made else CrashingWorld(real(), 4))
        return made[-1]

    monkeypatch.setattr(rollout, "make_world", make_world)
    res = run_rollouts("expert", [TEST_SEED, TEST_SEED + 1], ood=False, workers=1, max_steps=8,
                       progress=False)
    assert res[0]["sim_crash"] and not res[0]["success"] and res[0]["steps"] == 4
    assert res[0]["reason"].startswith("simulator crashed at step 4: error:")
    assert not res[1]["sim_crash"] and res[1]["reason"] == "no success within 8 steps"
    assert len(made) == 2                            # the worker built a new world after the crash


def test_a_cached_planner_makes_each_plan_once(tiny_root, tmp_path, monkeypatch):
    """With cache_dir, the same inputs read the kept plan back; another seed or gesture makes a new one."""
    from ttlib.vdm import sampling

    calls = []
    real = sampling.generate

    def counting(*args, **kw):
        calls.append(kw.get("seed"))
        return real(*args, **kw)

    monkeypatch.setattr(sampling, "generate", counting)
    frame = np.random.default_rng(0).integers(0, 255, (*config.profile().sim.image_hw, 3), dtype=np.uint8)
    planner = VideoPlanner("vdm_VLG", tiny_root, steps=1, cache_dir=tmp_path)
    g = ((10.0, 12.0), (30.0, 20.0))
    a = planner(frame, "put this to there", g, seed=3)
    b = planner(frame, "put this to there", g, seed=3)
    assert calls == [3] and np.array_equal(a, b) and b.dtype == np.uint8
    assert len(list((tmp_path / "vdm_VLG").glob("*.npy"))) == 1
    planner(frame, "put this to there", g, seed=4)
    planner(frame, "put this to there", ((11.0, 12.0), (30.0, 20.0)), seed=3)
    assert calls == [3, 4, 3]
    again = VideoPlanner("vdm_VLG", tiny_root, steps=1, cache_dir=tmp_path)   # a new process's planner
    assert np.array_equal(again(frame, "put this to there", g, seed=3), a) and len(calls) == 3


def test_the_diva_ablation_rows_act_on_the_same_cached_plans(tiny_root, tmp_path, monkeypatch, capsys):
    from ttlib.bench import rollouts as bench

    monkeypatch.setattr(config, "RUNS", tmp_path)
    args = ["--ablation", "temporal-noise", "--episodes", "1", "--seeds", f"{TEST_SEED}:{TEST_SEED + 1}",
            "--workers", "1", "--max-steps", "3", "--checkpoints", str(tiny_root)]
    assert bench.main(args) == 2                      # no variant trained yet: the stage is named
    assert "train_diva_ablations" in capsys.readouterr().err
    from ttlib.policy import ablations

    last_leg = len(ablations.budget_legs()) - 1
    for v in ("n8", "n8_no_noise"):   # a finished run: its last leg's checkpoint
        ablations.leg_dir(v, last_leg).mkdir(parents=True)
        shutil.copy(tiny_root / "diva" / "checkpoint.pt", ablations.leg_dir(v, last_leg) / "checkpoint.pt")
    out = tmp_path / "r.json"
    assert bench.main([*args, "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert list(res["rows"]) == ["diva-n8", "diva-n8_no_noise"]
    assert res["ablation"] == {"temporal-noise": ["diva-n8", "diva-n8_no_noise"]}
    a, b = (res["rows"][r] for r in res["ablation"]["temporal-noise"])
    assert a["variant"] == {"name": "n8", "num_goals": 8}
    assert b["variant"] == {"name": "n8_no_noise", "num_goals": 8, "temporal_noise": False}
    assert a["plans_aligned"] == b["plans_aligned"]   # the same plans, so the same verdicts
    assert len(list((tmp_path / "plans" / "vdm_VLG").glob("*.npy"))) == 2     # one per scene
    assert "| DiVA n8_no_noise on V+L+G plans |" in capsys.readouterr().out
    assert bench.main(["--episodes", "1"]) == 2       # neither methods nor an ablation
    assert "nothing to run" in capsys.readouterr().err
