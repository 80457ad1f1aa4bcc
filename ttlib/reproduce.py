"""``python -m ttlib reproduce``: the course's main job, every stage in order.

Each stage makes what later stages and the notebooks rely on (the shipped sample episodes, the
shipped checkpoints) or measures a part of the paper (the benchmarks), writing its JSON to
``results/``. A stage that is already done is skipped (its outputs exist and match), so rerunning
after an interruption resumes. ``--stages a,b`` runs a subset; ``--list`` names them.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from . import config

RESULTS = config.REPO_ROOT / "results"

# Seeds of the shipped sample: in-distribution from the start of the training range, OOD from the
# start of the OOD test range.
SAMPLE_TRAIN_SEEDS = "0:24"
SAMPLE_OOD_SEEDS = f"{config.seed_range('ood_test')[0]}:{config.seed_range('ood_test')[0] + 8}"


def stage_sample_episodes(args) -> dict:
    """Record data_samples/episodes: the few dozen demos that CI and the notebooks' quick paths use."""
    from .sim.recorder import main_record

    out = config.DATA_SAMPLES / "episodes"
    rc = main_record(["--episodes", "24", "--seeds", SAMPLE_TRAIN_SEEDS, "--out", str(out),
                      "--workers", str(args.workers)])
    rc |= main_record(["--episodes", "8", "--seeds", SAMPLE_OOD_SEEDS, "--out", str(out),
                       "--workers", str(args.workers), "--ood"])
    if rc:
        raise RuntimeError("recording the sample episodes failed")
    return {"episodes_dir": str(out.relative_to(config.REPO_ROOT))}


def _bench(name: str, extra: list[str], json_name: str | None = None):
    def run(args) -> dict:
        import importlib

        RESULTS.mkdir(exist_ok=True)
        out = RESULTS / f"{json_name or name}.json"
        module = importlib.import_module(f"ttlib.bench.{name}")
        rc = module.main([*extra, "--json", str(out)])
        if rc:
            raise RuntimeError(f"bench {name} failed with exit code {rc}")
        return {"json": str(out.relative_to(config.REPO_ROOT))}
    shown = f"{name} {' '.join(extra[:2])}" if json_name else name
    run.__doc__ = f"Run `python -m ttlib bench {shown}` and keep its JSON in results/{json_name or name}.json."
    return run


TRAIN_EPISODES = {"ci": 24, "laptop": 400, "gpu": 900}   # the paper trains DiVA on 900 demos
TRAIN_SEEDS = "100:2000"   # training range; the sample uses 0:24


def _record_stage(folder: str, counts: dict, seeds: str, what: str, kind: str = "demo",
                  after: str | None = None, doc: str | None = None):
    """A stage that records ``counts[profile]`` episodes of ``kind`` into runs/data/<folder> (resumes);
    with ``after``, it first refuses to start if runs/data/<after> reaches into ``seeds``."""
    def run(args) -> dict:
        from .sim.recorder import main_record

        if after is not None:
            _refuse_shared_seeds(after, seeds, folder)
        n = counts[config.profile_name()]
        out = config.RUNS / "data" / folder
        if main_record(["--kind", kind, "--episodes", str(n), "--seeds", seeds, "--out", str(out),
                        "--workers", str(args.workers)]):
            raise RuntimeError(f"recording the {what} failed")
        return {"episodes": n, "dir": str(out)}
    run.__doc__ = doc
    return run


stage_record_train = _record_stage("train", TRAIN_EPISODES, TRAIN_SEEDS, "training episodes",
                                   doc="Record the training demonstrations into runs/data/train "
                                       "(not shipped; resumes).")

# The video model's locator legs (vdm.stage1_locate): each training scene's second task, a demonstration
# that picks another block from the same first frame, so that only the prompt tells two clips apart.
stage_record_train_second = _record_stage("train_second", TRAIN_EPISODES, TRAIN_SEEDS,
                                          "second-task demonstrations", kind="second_task",
                                          doc="Record runs/data/train_second: a second task on each training scene "
                                              "(the video model's locator leg reads it beside runs/data/train).")


PERTURBED_EPISODES = {"ci": 8, "laptop": 600, "gpu": 900}
PERTURBED_SEEDS = "300000:302000"   # training range, apart from the clean demonstrations' seeds


stage_record_perturbed = _record_stage("perturbed", PERTURBED_EPISODES, PERTURBED_SEEDS,
                                       "perturbed demonstrations", kind="perturbed",
                                       doc="Record runs/data/perturbed: demonstrations executed with noise, labelled "
                                           "with the expert's clean actions (ttlib.sim.perturb, DART).")


# DiVA's phase 4: 500 more clean demonstrations and 300 more perturbed ones, so that it
# sees 900 + 900 as the paper's 900; kept apart from runs/data/train, which the video model reads.
TRAIN_MORE_EPISODES = {"ci": 4, "laptop": 500, "gpu": 500}
TRAIN_MORE_SEEDS = "500:2000"           # training range, after the 400 of runs/data/train (100:500)
PERTURBED_MORE_EPISODES = {"ci": 4, "laptop": 300, "gpu": 300}
PERTURBED_MORE_SEEDS = "300600:302000"  # after the 600 of runs/data/perturbed


def _manifest_seeds(folder: str) -> list[int]:
    """The seeds recorded in runs/data/<folder> (none if it has no manifest yet)."""
    from .data.episodes import read_manifest

    manifest = read_manifest(config.RUNS / "data" / folder)
    return [int(e["seed"]) for e in manifest["episodes"]] if manifest else []


def _refuse_shared_seeds(earlier: str, seeds: str, later: str):
    """Stop if runs/data/<earlier> already reaches the first seed of ``seeds`` (the recorder skips
    failed seeds, so a folder can run past its count): the two folders would share scenes."""
    held = _manifest_seeds(earlier)
    if held and max(held) >= int(seeds.split(":")[0]):
        raise RuntimeError(f"runs/data/{earlier} already holds seeds up to {max(held)}, inside {later}'s "
                           f"{seeds}: the two folders would share scenes")


stage_record_train_more = _record_stage(
    "train_more", TRAIN_MORE_EPISODES, TRAIN_MORE_SEEDS, "more training episodes", after="train",
    doc="Record runs/data/train_more: 500 more demonstrations for DiVA's phase 4 (not shipped; resumes).")


# The video model's wider legs read a second task on each of train_more's scenes too,
# so that its 500 new first frames also come with two prompts (as train_second does for train's).
stage_record_train_more_second = _record_stage("train_more_second", TRAIN_MORE_EPISODES, TRAIN_MORE_SEEDS,
                                               "second tasks on train_more's scenes", kind="second_task",
                                               doc="Record runs/data/train_more_second: a second task on each of "
                                                   "train_more's scenes (the video model's last leg reads it).")


stage_record_perturbed_more = _record_stage("perturbed_more", PERTURBED_MORE_EPISODES, PERTURBED_MORE_SEEDS,
                                            "more perturbed demonstrations", kind="perturbed",
                                            doc="Record runs/data/perturbed_more: 300 more perturbed "
                                                "demonstrations for DiVA's phase 4.")


# DiVA's phase 5: 1,000 more of each, seeds after the folders above, so that it trains on
# 1,900 clean + 1,900 perturbed demonstrations (phase 4's extra scenes helped OOD scenes most).
TRAIN_EXTRA_EPISODES = {"ci": 4, "laptop": 1000, "gpu": 1000}
TRAIN_EXTRA_SEEDS = "2000:4000"           # after train_more's range (500:2000)
PERTURBED_EXTRA_EPISODES = {"ci": 4, "laptop": 1000, "gpu": 1000}
PERTURBED_EXTRA_SEEDS = "302000:304000"   # after perturbed_more's range (300600:302000)
stage_record_train_extra = _record_stage(
    "train_extra", TRAIN_EXTRA_EPISODES, TRAIN_EXTRA_SEEDS, "extra training episodes", after="train_more",
    doc="Record runs/data/train_extra: 1,000 more demonstrations for DiVA's phase 5 (not shipped; resumes).")


stage_record_perturbed_extra = _record_stage("perturbed_extra", PERTURBED_EXTRA_EPISODES, PERTURBED_EXTRA_SEEDS,
                                             "extra perturbed demonstrations", kind="perturbed",
                                             doc="Record runs/data/perturbed_extra: 1,000 more perturbed "
                                                 "demonstrations for DiVA's phase 5.")


# The video model's generalisation gap (0.75 of its own training scenes aligned, 0.41 of validation)
# closed most when its legs saw more scenes (400 -> 1,900), so a further leg reads 1,000 new scenes; a second task on each
# is there for a leg after it (recording and encoding both cost time: one folder at a time).
TRAIN_WIDE_EPISODES = {"ci": 4, "laptop": 1000, "gpu": 1000}
TRAIN_WIDE_SEEDS = "4000:8000"            # after train_extra's range (2000:4000)
stage_record_train_wide = _record_stage(
    "train_wide", TRAIN_WIDE_EPISODES, TRAIN_WIDE_SEEDS, "wide training episodes", after="train_extra",
    doc="Record runs/data/train_wide: 1,000 demonstrations on new scenes for the video model's last leg.")


stage_record_train_wide_second = _record_stage(
    "train_wide_second", TRAIN_WIDE_EPISODES, TRAIN_WIDE_SEEDS, "second tasks on train_wide's scenes",
    kind="second_task", doc="Record runs/data/train_wide_second: a second task on each of train_wide's scenes.")


# The step from 1,900 to 2,900 scenes (1.5x) could not be told from 2,400 more steps on
# the old ones, where 400 -> 1,900 (4.75x) had been the largest gain; so 2,000 more
# scenes, seeds after train_wide's (4000:5000 of its range). A leg on them and train_wide_second
# (6,800 clips of 4,900 scenes) aligned 45 of 64 fresh validation scenes against the shipped leg's
# 44, so that alone did not ship. The faint-block legs read both (with the faint blocks drawn
# more often: more grey clips to draw from).
TRAIN_VAST_EPISODES = {"ci": 4, "laptop": 2000, "gpu": 2000}
TRAIN_VAST_SEEDS = "8000:14000"           # after train_wide's range (4000:8000)
stage_record_train_vast = _record_stage(
    "train_vast", TRAIN_VAST_EPISODES, TRAIN_VAST_SEEDS, "vast training episodes", after="train_wide",
    doc="Record runs/data/train_vast: 2,000 demonstrations on new scenes for the video model's last leg.")


# Of the V+L's 64 test plans before the colour-twin legs, those whose named block has a colour twin (the same
# colour, the other shape) aligned 5 of 14, the others 47 of 50; most misaligned plans moved the twin.
# So a twin task on the training scenes (ttlib.sim.tasks.twin_task_spec): the same first frame as the
# scene's own demonstration, a prompt that differs in the shape word. About 1 scene in 6 has a feasible
# one, so 1,000 twin tasks reach seed 5,314; 559 of them share their scene with a demonstration of
# train, train_more, train_extra or train_wide (the others' seeds lie between those folders').
TRAIN_TWIN_EPISODES = {"ci": 2, "laptop": 1000, "gpu": 1000}
TRAIN_TWIN_SEEDS = "100:14000"            # the demonstration folders' seeds: their scenes again
stage_record_train_twin = _record_stage("train_twin", TRAIN_TWIN_EPISODES, TRAIN_TWIN_SEEDS,
                                        "twin tasks on the training scenes", kind="twin_task",
                                        doc="Record runs/data/train_twin: on training scenes whose pick has a "
                                            "colour twin, a task that picks the twin.")


# A twin task is the sharpest lesson beside its scene's own demonstration (one first
# frame, two prompts that differ in the shape word, two motions), but 441 of train_twin's 1,000 seeds
# lie between the demonstration folders' ranges, so their scene has no demonstration. This stage
# records the demonstration on exactly those seeds.
TWIN_PAIR_FOLDERS = ("train", "train_more", "train_extra", "train_wide", "train_vast")


def unpaired_twin_seeds(twin: str = "train_twin", paired_by: tuple = TWIN_PAIR_FOLDERS) -> list[int]:
    """The seeds of runs/data/<twin> whose scene has no demonstration in ``paired_by``, in order."""
    seeds = _manifest_seeds(twin)
    if not seeds:
        raise RuntimeError(f"runs/data/{twin} has no episodes: run the record_{twin} stage first")
    paired = set().union(*(_manifest_seeds(f) for f in paired_by))
    return [s for s in seeds if s not in paired]


def _twin_pair_stage(twin: str, folder: str, paired_by: tuple, doc: str):
    """A stage that records into runs/data/<folder> the demonstration of each scene of runs/data/<twin>
    that has none in ``paired_by``."""
    def run(args) -> dict:
        from .sim.recorder import record

        seeds = unpaired_twin_seeds(twin, paired_by)
        out = config.RUNS / "data" / folder
        if not seeds:   # every twin scene already has its demonstration
            return {"episodes": 0, "seeds": 0, "dir": str(out)}
        summary = record(len(seeds), seeds, out, workers=args.workers)
        return {"episodes": len(summary["recorded"]) + len(summary["kept"]), "seeds": len(seeds), "dir": str(out)}
    run.__doc__ = doc
    return run


stage_record_train_twin_pair = _twin_pair_stage(
    "train_twin", "train_twin_pair", TWIN_PAIR_FOLDERS,
    doc="Record runs/data/train_twin_pair: the demonstration of each train_twin scene that has none.")


# The first colour-twin leg (the twin tasks beside their scenes' demonstrations) switched the block
# with the shape word in 17 of 32 twin validation scenes against 3 before, so 1,000 more twin tasks on the
# training scenes after train_twin's (it reached seed 5,314), and their scenes' demonstrations. The
# pairs are checked against the folders the last leg reads alone (train_vast is not one of them), so the
# pair folder holds the same seeds wherever it is recorded.
TRAIN_TWIN_SECOND_SEEDS = "5315:14000"   # after train_twin's last seed
stage_record_train_twin_second = _record_stage(
    "train_twin_second", TRAIN_TWIN_EPISODES, TRAIN_TWIN_SECOND_SEEDS, "more twin tasks on the training scenes",
    kind="twin_task", after="train_twin",
    doc="Record runs/data/train_twin_second: 1,000 more twin tasks, on the training scenes after train_twin's.")
TWIN_SECOND_PAIR_FOLDERS = ("train", "train_more", "train_extra", "train_wide", "train_twin_pair")
stage_record_train_twin_second_pair = _twin_pair_stage(
    "train_twin_second", "train_twin_second_pair", TWIN_SECOND_PAIR_FOLDERS,
    doc="Record runs/data/train_twin_second_pair: the demonstration of each train_twin_second scene that has none.")


# For DiVA's recipe from scratch (profile key policy.scratch): 2,000 demonstrations whose
# turn to the cube is executed 0-20 steps late (ttlib.sim.perturb, NoiseSettings.turn_delay_max);
# seeds after the phase-5 folders (perturbed_extra).
PERTURBED_TURN_EPISODES = {"ci": 4, "laptop": 2000, "gpu": 2000}
PERTURBED_TURN_SEEDS = "306000:309000"
stage_record_perturbed_turn = _record_stage("perturbed_turn", PERTURBED_TURN_EPISODES, PERTURBED_TURN_SEEDS,
                                            "delayed-turn demonstrations", kind="perturbed_turn",
                                            doc="Record runs/data/perturbed_turn: 2,000 demonstrations executed with "
                                                "noise whose turn to the cube comes 0-20 steps late (DiVA's data).")


HALF_MIN_NUMEL = 1024   # weight tensors at least this big ship in float16


def half_weights(state: dict) -> dict:
    """Large float tensors as float16 (half the bytes; load_state_dict casts them back). Small
    ones (biases, norms, the action normalisers' tiny stds, the latent scale) stay float32."""
    import torch

    return {k: v.half() if torch.is_tensor(v) and v.is_floating_point() and v.numel() >= HALF_MIN_NUMEL
            else v for k, v in state.items()}


def export_checkpoint(run_ckpt: Path, target: Path, half: bool = True) -> Path:
    """Copy a training checkpoint for shipping, with its provenance JSON: without its optimizer
    state, large weights in float16 (together a sixth of the size; ``half=False`` keeps float32).
    Benchmarks measure these shipped weights, so the rounding is inside every reported figure."""
    import shutil

    from .train import load_checkpoint, save_checkpoint

    ckpt = load_checkpoint(run_ckpt)
    slim = {**ckpt, "optimizer": None}
    if slim.get("ema") is not None:          # ship the averaged weights only
        slim["model"], slim["ema"] = slim["ema"], None
    if half:
        slim["model"] = half_weights(slim["model"])
    target.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(target, slim)
    shutil.copyfile(run_ckpt.with_suffix(".json"), target.with_suffix(".json"))
    return target


def _train_metrics(res, wall: float) -> dict:
    """What a shipped checkpoint records of its training: the mean of the last 100 losses and the
    whole recipe's wall time."""
    last = res.losses[-100:]
    return {"final_loss_mean_100": sum(last) / max(1, len(last)), "train_wall_time_s": wall}


def _ship_policy(res, kind: str, wall: float) -> dict:
    """Ship the last phase's checkpoint with its loss and the whole recipe's wall time."""
    return {"checkpoint": _ship(res.checkpoint, kind, _train_metrics(res, wall)), "wall_time_s": wall}


def _train_policy_stage(kind: str):
    def run(args) -> dict:
        from .policy.training import train_legs, train_phase, train_policy

        run_dir = config.RUNS / "policy" / kind
        settings = config.profile_dict()["policy"]
        scratch = settings.get("scratch")
        if settings.get("act_recipe") not in (None, "scratch"):
            raise ValueError(f"policy.act_recipe is {settings['act_recipe']!r}: 'scratch' (DiVA's legs) or "
                             f"leave it out (phase 1's settings)")
        if scratch and (kind == "diva" or settings.get("act_recipe") == "scratch"):
            # one run from scratch, in legs, instead of phases 1-5 (ACT: DiVA's own legs)
            res = train_legs(kind, scratch, lambda i: config.RUNS / "policy" / f"{kind}_scratch_{i}",
                             name="scratch")
            return _ship_policy(res, kind, res.wall_time_s)
        res = train_policy(kind, config.RUNS / "data" / "train", run_dir=run_dir)
        wall = res.wall_time_s
        finetune = config.profile_dict()["policy"].get("finetune")
        if kind == "diva" and finetune:   # phase 2 starts from phase 1's weights
            res = train_policy(kind, config.RUNS / "data" / "train", run_dir=config.RUNS / "policy" / "diva_finetune",
                               init=res.checkpoint, phase=finetune)
            wall += res.wall_time_s
        # phase 3: clean + perturbed demonstrations, from phase 2; phase 4: the same on 900 + 900
        # phase 5: + train_extra, perturbed_extra (1,900 + 1,900)
        for name, folder in (("recover", "diva_recover"), ("more", "diva_more_data"),
                             ("extra", "diva_extra_data")):
            spec = config.profile_dict()["policy"].get(name)
            if kind != "diva" or not spec:
                continue
            res = train_phase(kind, spec, config.RUNS / "policy" / folder, res.checkpoint, name=name)
            wall += res.wall_time_s
        return _ship_policy(res, kind, wall)
    run.__doc__ = (f"Train the {kind} policy on runs/data/train"
                   + (" and more (the profile's policy.scratch phase where it has one, else phases 1-5)"
                      if kind == "diva" else
                      " and more (DiVA's policy.scratch legs where the profile's act_recipe names them)")
                   + f"; ship it to data_samples/checkpoints/{kind}.")
    return run


MOTION_EPISODES = {"ci": 8, "laptop": 300, "gpu": 1000}
MOTION_SEEDS = "500000:501000"   # training range, apart from the demonstrations' seeds


stage_record_motion = _record_stage("motion", MOTION_EPISODES, MOTION_SEEDS, "motion episodes",
                                    kind="motion",
                                    doc="Record runs/data/motion: generic arm motion, pushes and drops (the video "
                                        "model's stage 0).")


def _ship(run_ckpt: Path, name: str, metrics: dict, half: bool = True) -> str:
    from .train import update_metrics

    target = config.DATA_SAMPLES / "checkpoints" / name / "checkpoint.pt"
    export_checkpoint(run_ckpt, target, half=half)
    update_metrics(target, metrics)
    return str(target.relative_to(config.REPO_ROOT))


def stage_train_vdm_autoencoder(args) -> dict:
    """Train the video model's autoencoder on the demonstrations' frames; ship data_samples/checkpoints/vdm_autoencoder."""
    from .data.episodes import load_folder
    from .vdm.training import train_autoencoder_on

    eps = load_folder(config.RUNS / "data" / "train", ood=False)   # the same world the motion clips show
    held_out = load_folder(config.DATA_SAMPLES / "episodes", ood=True)   # OOD test seeds: never trained on
    model, res = train_autoencoder_on(eps, run_dir=config.RUNS / "vdm" / "autoencoder", val_episodes=held_out)
    # float32 (2 MB): the video models learn its latents, and the decoder stage keeps its encoder exact
    return {"checkpoint": _ship(res.checkpoint, "vdm_autoencoder", {"train_wall_time_s": res.wall_time_s},
                                half=False),
            "wall_time_s": res.wall_time_s}


def stage_train_vdm_decoder(args) -> dict:
    """Fine-tune the shipped autoencoder's decoder alone (MSE with latent noise; the encoder, so every
    latent, stays as it was); ship it back to data_samples/checkpoints/vdm_autoencoder."""
    import json

    from .data.episodes import load_folder
    from .train import load_checkpoint
    from .vdm.autoencoder import finetune_decoder
    from .vdm.training import episode_frames, load_autoencoder

    shipped = config.DATA_SAMPLES / "checkpoints" / "vdm_autoencoder" / "checkpoint.pt"
    first = load_checkpoint(shipped)
    if first.get("config", {}).get("decoder_finetune"):
        raise ValueError(f"{shipped} already has a fine-tuned decoder: run train_vdm_autoencoder first "
                         "(this stage starts from the autoencoder's first phase)")
    d = config.profile_dict()["vdm"]["autoencoder"]["decoder_finetune"]
    model = load_autoencoder(shipped)
    frames = episode_frames(load_folder(config.RUNS / "data" / "train", ood=False), 2)
    val = episode_frames(load_folder(config.DATA_SAMPLES / "episodes", ood=True), 4)
    model, res = finetune_decoder(model, frames, d["steps"], run_dir=config.RUNS / "vdm" / "decoder",
                                  batch_size=d["batch_size"], lr=d["lr"], val_frames=val,
                                  loss=d["loss"], latent_noise=d["latent_noise"])
    first_wall = float(json.loads(shipped.with_suffix(".json").read_text())["metrics"]["train_wall_time_s"])
    return {"checkpoint": _ship(res.checkpoint, "vdm_autoencoder",
                                {"train_wall_time_s": first_wall + res.wall_time_s,
                                 "first_phase_wall_time_s": first_wall,
                                 "decoder_wall_time_s": res.wall_time_s}, half=False),
            "wall_time_s": res.wall_time_s}


def _train_vdm_stage(stage: str, mode: str, data: str, init: str | None):
    def run(args) -> dict:
        from .vdm.sampling import checkpoint_path
        from .vdm.training import load_autoencoder, train_video_stage

        ae = load_autoencoder(checkpoint_path("vdm_autoencoder"))
        init_ckpt = checkpoint_path(init) if init else None
        name = "vdm_stage0" if stage == "stage0" else f"vdm_{mode}"
        res = train_video_stage(stage, config.RUNS / "data" / data, ae, mode=mode, init=init_ckpt,
                                run_dir=config.RUNS / "vdm" / name)
        wall = res.wall_time_s
        longer = config.profile_dict()["vdm"].get("stage1_long")
        if stage == "stage1" and longer and mode in longer["modes"]:   # go on from those weights
            settings = {k: v for k, v in longer.items() if k != "modes"}
            res = train_video_stage(stage, config.RUNS / "data" / data, ae, mode=mode, init=res.checkpoint,
                                    run_dir=config.RUNS / "vdm" / f"{name}_long", settings=settings)
            wall += res.wall_time_s
        legs = config.profile_dict()["vdm"].get("stage1_locate") or ()
        for i, leg in enumerate(legs):   # the locator legs, each from the last one's weights
            if stage != "stage1" or mode not in leg["modes"]:
                continue
            from .data.episodes import load_folder

            folders = [config.RUNS / "data" / f for f in leg["data"]]
            missing = [f for f in folders if not (f / "manifest.json").is_file()]
            if missing:
                raise FileNotFoundError(f"the locator leg reads {[str(f) for f in missing]}: run "
                                        f"{', '.join('record_' + f.name for f in missing)} first")
            episodes = [ep for f in folders for ep in load_folder(f, ood=False)]
            settings = {k: v for k, v in leg.items() if k not in ("modes", "data")}
            res = train_video_stage(stage, episodes, ae, mode=mode, init=res.checkpoint,
                                    run_dir=config.RUNS / "vdm" / f"{name}_locate_{i}", settings=settings,
                                    unet={"locator": True}, cache_dir=config.RUNS / "vdm" / "latent_cache")
            wall += res.wall_time_s
        return {"checkpoint": _ship(res.checkpoint, name, _train_metrics(res, wall)), "wall_time_s": wall}
    run.__doc__ = (f"Train the video model's {stage} ({mode}) on runs/data/{data}"
                   + (f", from {init}" if init else "")
                   + (" (then the profile's stage1_long and stage1_locate)" if mode == "VL" else "") + ".")
    return run


def stage_train_avdc_like(args) -> dict:
    """Train the AVDC-like baseline (a pixel-space V+L video model, from scratch) on runs/data/train;
    ship data_samples/checkpoints/avdc_like."""
    from .vdm.pixel import STAGE, train_avdc_like

    res = train_avdc_like(config.RUNS / "data" / "train", run_dir=config.RUNS / "vdm" / STAGE)
    return {"checkpoint": _ship(res.checkpoint, STAGE, _train_metrics(res, res.wall_time_s)),
            "wall_time_s": res.wall_time_s}


def stage_train_vdm_features(args) -> dict:
    """Train the course's video feature net (for the Frechet distance) on ground-truth training clips."""
    from .vdm.features import train_course_feature_net

    res = train_course_feature_net(config.RUNS / "data" / "train", run_dir=config.RUNS / "vdm" / "features")
    return {"checkpoint": _ship(res.checkpoint, "vdm_features", {"train_wall_time_s": res.wall_time_s}),
            "wall_time_s": res.wall_time_s}


def stage_train_labeling_detector(args) -> dict:
    """Record runs/labeling/train (the gripper detector's demonstrations) and train and ship data_samples/checkpoints/labeling_detector."""
    from .labeling.detector import reproduce_stage

    return reproduce_stage(args)


def _train_gesture_stage(name: str, base: str):
    """A stage that trains the gesture branch beside the shipped ``base`` video model (vdm_V:
    V+G, vdm_VL: V+L+G) on the profile's ``vdm.gesture.data`` folders and ships it as ``name``."""
    def run(args) -> dict:
        from .vdm.controlnet import export_branch
        from .vdm.gesture_training import gesture_demonstrations, train_gesture_branch
        from .vdm.sampling import checkpoint_path, default_autoencoder

        episodes = gesture_demonstrations()
        g = config.profile_dict()["vdm"]["gesture"]
        # V+G has its own recipe where a profile gives one (the V UNet has no locator head)
        phases = (g.get("phases_V") if base == "vdm_V" else None) or g.get("phases") or ({},)
        res, wall = None, 0.0
        for i, phase in enumerate(phases):   # each phase starts from the last one's branch
            run_dir = config.RUNS / "controlnet" / (name if i == 0 else f"{name}_phase{i + 1}")
            res = train_gesture_branch(checkpoint_path(base), episodes, default_autoencoder(), run_dir=run_dir,
                                       settings=phase, init=None if res is None else res.checkpoint)
            wall += res.wall_time_s
        target = config.DATA_SAMPLES / "checkpoints" / name / "checkpoint.pt"
        export_branch(res.checkpoint, target)
        from .train import update_metrics

        update_metrics(target, _train_metrics(res, wall))
        return {"checkpoint": str(target.relative_to(config.REPO_ROOT)), "wall_time_s": wall}
    run.__doc__ = (f"Train the gesture ControlNet beside {base} ({'V+L+G' if base == 'vdm_VL' else 'V+G'}) "
                   f"on the profile's vdm.gesture data; ship data_samples/checkpoints/{name}.")
    return run


def stage_train_diva_plans(args) -> dict:
    """Fine-tune the shipped DiVA on the V+L+G model's plans of runs/data/train's scenes
    (ttlib.policy.plan_tuning; the plans are cached in runs/plans); ship
    data_samples/checkpoints/diva_plans, the policy of the video rows."""
    from .policy.plan_tuning import train_plan_tuned

    res = train_plan_tuned(workers=max(1, int(getattr(args, "workers", None) or 1)))
    return _ship_policy(res, "diva_plans", res.wall_time_s)


def _ablations_stage(module: str, what: str):
    """A stage that trains every variant of ``module`` (ttlib.vdm.ablations or
    ttlib.policy.ablations) at the profile's one budget; each run resumes, a finished one is kept."""
    def run(args) -> dict:
        import importlib

        ablations = importlib.import_module(module)
        out = {}
        for name in ablations.VARIANTS:
            res = ablations.train_variant(name)
            out[name] = {"checkpoint": str(config.repo_relative(res.checkpoint)), "wall_time_s": res.wall_time_s}
        return out
    run.__doc__ = f"Train every {what} of {module} at the profile's one budget (each run resumes)."
    return run


stage_train_gesture_ablations = _ablations_stage(
    "ttlib.vdm.ablations", "gesture-branch variant (the ablations and the automatic-label branch)")
stage_train_diva_ablations = _ablations_stage(
    "ttlib.policy.ablations", "DiVA variant (N goal frames, temporal noise)")


STAGES = {
    "sample_episodes": stage_sample_episodes,
    "bench_sim": _bench("sim", ["--episodes", "200", "--workers", "2"]),
    "record_train": stage_record_train,
    "record_train_second": stage_record_train_second,
    "train_diva": _train_policy_stage("diva"),
    "train_act_v": _train_policy_stage("act_v"),
    "train_act_vl": _train_policy_stage("act_vl"),
    "train_act_vlg": _train_policy_stage("act_vlg"),
    "bench_edm": _bench("edm", []),
    "record_motion": stage_record_motion,
    "record_perturbed": stage_record_perturbed,
    "record_train_more": stage_record_train_more,
    "record_train_more_second": stage_record_train_more_second,
    "record_perturbed_more": stage_record_perturbed_more,
    "record_train_extra": stage_record_train_extra,
    "record_perturbed_extra": stage_record_perturbed_extra,
    "record_train_wide": stage_record_train_wide,
    "record_train_wide_second": stage_record_train_wide_second,
    "record_train_vast": stage_record_train_vast,
    "record_train_twin": stage_record_train_twin,
    "record_train_twin_pair": stage_record_train_twin_pair,
    "record_train_twin_second": stage_record_train_twin_second,
    "record_train_twin_second_pair": stage_record_train_twin_second_pair,
    "record_perturbed_turn": stage_record_perturbed_turn,
    "train_vdm_autoencoder": stage_train_vdm_autoencoder,
    "train_vdm_decoder": stage_train_vdm_decoder,
    "train_vdm_stage0": _train_vdm_stage("stage0", "V", "motion", None),
    "train_vdm_V": _train_vdm_stage("stage1", "V", "train", "vdm_stage0"),
    "train_vdm_VL": _train_vdm_stage("stage1", "VL", "train", "vdm_stage0"),
    "train_vdm_features": stage_train_vdm_features,
    "train_avdc_like": stage_train_avdc_like,
    "train_labeling_detector": stage_train_labeling_detector,
    "bench_labeling": _bench("labeling", ["--episodes", "100"]),
    "train_vdm_VLG": _train_gesture_stage("vdm_VLG", "vdm_VL"),
    "train_vdm_VG": _train_gesture_stage("vdm_VG", "vdm_V"),
    "train_gesture_ablations": stage_train_gesture_ablations,
    "bench_ablations": _bench("ablations", []),
    "bench_vdm": _bench("vdm", []),
    "bench_align": _bench("align", []),
    # the paper's Table 3 in one JSON: the ceilings, the baselines and the three video planners
    "bench_rollouts": _bench("rollouts", ["--methods", "expert,diva-oracle,act-v,act-vl,act-vlg,avdc-like,"
                                          "video-vl,video-vg,video-vlg", "--episodes", "100", "--workers", "2"]),
    "train_diva_ablations": stage_train_diva_ablations,
    "train_diva_plans": stage_train_diva_plans,
    "bench_diva_ablations": _bench("rollouts", ["--ablation", "n-goals,temporal-noise", "--episodes", "100",
                                                "--workers", "2"], json_name="rollouts_diva_ablations"),
}
# What `reproduce` runs by default, in order: data, the video model, the policies, the benchmarks
# that need them. On 2 fp32 cores the logged stages take about 15 hours, 11 of them the video
# model's training (the README's table of stages); each stage resumes.
DEFAULT_STAGES = ["sample_episodes", "bench_sim", "bench_edm", "record_train", "record_perturbed",
                  "record_train_more", "record_perturbed_more", "record_train_extra",
                  "record_perturbed_extra", "record_perturbed_turn", "record_train_second",
                  "record_train_more_second", "record_train_wide", "record_train_wide_second", "record_train_vast",
                  "record_train_twin", "record_train_twin_pair", "record_train_twin_second",
                  "record_train_twin_second_pair", "record_motion",
                  "train_vdm_autoencoder", "train_vdm_decoder", "train_vdm_stage0", "train_vdm_V", "train_vdm_VL",
                  "train_vdm_features", "train_vdm_VLG", "train_vdm_VG", "train_labeling_detector",
                  "train_gesture_ablations", "bench_ablations", "bench_labeling", "bench_vdm", "bench_align", "train_diva", "train_diva_plans", "train_act_v", "train_act_vl",
                  "train_act_vlg", "train_avdc_like", "bench_rollouts", "train_diva_ablations",
                  "bench_diva_ablations"]


def folders_read(profile: dict | None = None) -> set[str]:
    """The runs/data folders a profile's training reads, as the training stages choose them: train
    (the autoencoder, V, V+L, the policies), motion (stage 0), the video model's locator legs'
    ``data``, and DiVA's: its scratch legs' ``data`` where the profile has them, else phases 3-5's,
    and the DiVA ablations' budget's."""
    from .policy.training import as_legs

    p = config.profile_dict() if profile is None else profile
    found = {"train", "motion"}
    for leg in p["vdm"].get("stage1_locate") or ():
        found.update(leg["data"])
    found.update(p["vdm"].get("gesture", {}).get("data", ()))   # the gesture branch's
    policy = p["policy"]
    if policy.get("scratch"):
        specs = as_legs(policy["scratch"])
    else:
        specs = [policy[name] for name in ("recover", "more", "extra") if policy.get(name)]
    if policy.get("ablation"):
        specs += as_legs(policy["ablation"])
    for spec in specs:
        found.update(spec.get("data", ("train",)))
    return found


def default_stages(profile: dict | None = None) -> list[str]:
    """DEFAULT_STAGES without the recordings this profile's training never reads (the
    laptop profile's DiVA, one run from scratch, reads none of phases 3-5's folders)."""
    read = folders_read(profile)
    return [s for s in DEFAULT_STAGES if not s.startswith("record_") or s[len("record_"):] in read]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ttlib reproduce", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--stages", default=None,
                    help="comma-separated stages to run (default: DEFAULT_STAGES without the recordings "
                         f"this profile never reads: {','.join(default_stages())})")
    ap.add_argument("--workers", type=int, default=2, help="worker processes for the simulator")
    ap.add_argument("--list", action="store_true", help="list the stages and exit")
    args = ap.parse_args(argv)
    if args.list:
        by_default = default_stages()
        for name, fn in STAGES.items():
            mark = "*" if name in by_default else " "
            print(f"{mark} {name:<29} {(fn.__doc__ or '').strip().splitlines()[0]}")
        print("(* runs by default)")
        return 0
    names = default_stages() if args.stages is None else [s for s in args.stages.split(",") if s]
    unknown = [s for s in names if s not in STAGES]
    if unknown:
        ap.error(f"unknown stages {unknown}; choose from {list(STAGES)}")
    for name in names:
        t0 = time.perf_counter()
        print(f"== reproduce: {name}", flush=True)
        info = STAGES[name](args)
        entry = {**_repo_relative(info), "wall_time_s": round(time.perf_counter() - t0, 1)}
        _log_stage(name, entry)   # after each stage: a run stopped later keeps what it finished
        print(f"== {name} done in {entry['wall_time_s']} s", flush=True)
    return 0


def _repo_relative(info: dict) -> dict:
    """``info`` with absolute paths inside the repository written from its root, so
    that the log reads the same on every machine."""
    return {k: config.repo_relative(v) for k, v in info.items()}


def _log_stage(name: str, entry: dict) -> None:
    """Merge one stage's entry into results/reproduce_log.json (the other stages' entries stay)."""
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / "reproduce_log.json"
    earlier = json.loads(path.read_text()) if path.exists() else {}
    path.write_text(json.dumps({**earlier, name: entry}, indent=2) + "\n")
