"""tools/twin_swap_probe.py: the twin's prompt differs from the scene's own in the shape word alone."""
from _tools import load_tool
from ttlib.sim.tasks import Task, colour_twin, regular_prompt, sample_episode_spec

probe = load_tool("twin_swap_probe")


def _twin_scenes(n):
    found, seed = [], 100
    while len(found) < n:
        scene, task = sample_episode_spec(seed, ood=False)
        twin = colour_twin(scene, task.pick)
        if twin is not None:
            found.append((scene, task, twin))
        seed += 1
    return found


def test_the_swapped_task_picks_the_twin_and_keeps_the_reference_or_swaps_roles():
    assert probe.swapped_task(Task("behind", 0, 2), 1) == Task("behind", 1, 2)
    assert probe.swapped_task(Task("on_top_of", 0, 1), 1) == Task("on_top_of", 1, 0)   # the twin was the reference


def test_the_two_prompts_differ_in_the_shape_word_alone():
    for scene, task, twin in _twin_scenes(6):
        own, other = regular_prompt(scene, task), regular_prompt(scene, probe.swapped_task(task, twin))
        changed = [(a, b) for a, b in zip(own.split(), other.split()) if a != b]
        assert len(own.split()) == len(other.split()) and changed, (own, other)
        assert all({a, b} == {"cube", "cylinder"} for a, b in changed), (own, other)


def test_twin_seeds_keeps_the_scenes_whose_named_block_has_a_colour_twin():
    specs = {s: sample_episode_spec(s, ood=False) for s in range(100, 160)}
    expected = [s for s, (scene, task) in specs.items() if colour_twin(scene, task.pick) is not None]
    assert probe.twin_seeds(range(100, 160)) == expected and 0 < len(expected) < 60
