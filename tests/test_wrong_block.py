"""tools/wrong_block.py: what the block a misaligned plan moved is to its task."""
from _tools import load_tool
from ttlib import config
from ttlib.sim.tasks import colour_twin, sample_episode_spec

wrong_block = load_tool("wrong_block")


def test_each_other_block_gets_one_role():
    lo, _ = config.seed_range("val")
    seen = set()
    for seed in range(lo, lo + 40):
        scene, task = sample_episode_spec(seed, ood=False)
        twin = colour_twin(scene, task.pick)
        for n in range(len(scene.blocks)):
            if n == task.pick:
                continue
            r = wrong_block.role(scene, task, n)
            seen.add(r.split(" (")[0])
            if n == task.place_ref:
                assert r.startswith("the reference")
            elif n == twin:
                assert r == "the colour twin"
            elif scene.blocks[n].shape == scene.blocks[task.pick].shape:
                assert r == "same shape"
            else:
                assert r == "another"
    assert {"the reference", "same shape", "another"} <= seen


def test_the_scene_line_regex_reads_old_and_new_outputs():
    new = wrong_block.SCENE.search("  seed 2000007 'put the red cube behind the blue cylinder' (-0.012): "
                                   "block 2 left its start (only 40% of it is still there)")
    assert new[1] == "2000007" and new[3] == "-0.012" and new[4].startswith("block 2 left")
    old = wrong_block.SCENE.search("  seed 2000008 'put the red cube behind the blue cylinder': aligned")
    assert old[3] is None and old[4] == "aligned"
