"""tools/plan_quality.py's choice of scenes: `--skip K` moves to fresh seeds of the same split."""
from _tools import load_tool
from ttlib import config

plan_quality = load_tool("plan_quality")


def test_skip_moves_to_the_next_seeds_of_the_split():
    lo, hi = config.seed_range("val")
    assert plan_quality.scene_seeds("val", 4) == [lo, lo + 1, lo + 2, lo + 3]
    fresh = plan_quality.scene_seeds("val", 64, skip=64)
    assert fresh[0] == lo + 64 and len(fresh) == 64 and fresh[-1] < hi
    assert not set(fresh) & set(plan_quality.scene_seeds("val", 64))   # no scene chosen on before


def test_the_training_split_skips_the_sample_seeds():
    seeds = plan_quality.scene_seeds("train", 3, skip=2)
    assert seeds == [102, 103, 104] and all(config.split_of_seed(s) == "train" for s in seeds)


def test_by_colour_counts_each_named_blocks_colour():
    from types import SimpleNamespace

    from ttlib.data.episodes import load_folder, sample_episodes_dir
    from ttlib.sim.tasks import Task

    eps = load_folder(sample_episodes_dir(), ood=False, limit=3)
    verdicts = [SimpleNamespace(aligned=a) for a in (True, False, True)]
    tally = plan_quality.by_colour(eps, verdicts)
    assert sum(n for _, n in tally.values()) == 3 and sum(k for k, _ in tally.values()) == 2
    first = eps[0].scene["blocks"][Task.from_dict(eps[0].task).pick]["colour"]
    assert first in eps[0].prompt and tally[first][0] >= 1     # the prompt names that colour


def test_rule_of_counts_equal_rules_together():
    # the judge's failure sentences differ in their numbers and block indices; the rule does not
    assert plan_quality.rule_of("block 2 left its start (only 41% of it is still there)") == "block N left its start"
    assert plan_quality.rule_of("block 0 moved 3.5 px") == plan_quality.rule_of("block 3 moved 12.0 px")
    assert plan_quality.rule_of("picked block ended 9.1 px from its goal (at most 6.0)") == \
        "picked block ended N px from its goal"
