"""tools/compare_plans.py: two plan_quality outputs on the same scenes, compared scene by scene."""
import pytest

from _tools import load_tool

compare_plans = load_tool("compare_plans")


def _output(tmp_path, name, aligned):
    lines = ["runs/x/checkpoint.pt: 4 in-distribution validation scenes, 25 Heun steps", "",
             "V+L plans, guidance 1 -> 3 without all: each scene"]
    lines += [f"  seed {1000000 + i} 'put the red cube behind the blue cube': "
              + ("aligned" if ok else "picked block still at its start (80% of it)") for i, ok in enumerate(aligned)]
    lines += ["", "V+L plans, guidance 1 -> 1.5 without all: each scene",   # a second section is not read
              "  seed 1000000 'put the red cube behind the blue cube': aligned"]
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def test_compare_plans_counts_the_disagreements(tmp_path, capsys):
    a = _output(tmp_path, "a.txt", [True, True, False, False])
    b = _output(tmp_path, "b.txt", [True, False, True, True])
    assert compare_plans.verdicts(a) == {1000000: True, 1000001: True, 1000002: False, 1000003: False}
    assert compare_plans.main([str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "both 1, only the first 1, only the second 2, neither 0" in out
    assert "p = 1.000" in out and "0.50 [0.15, 0.85] (2 / 4)" in out


def test_compare_plans_refuses_other_files_and_other_scenes(tmp_path):
    junk = tmp_path / "junk.txt"
    junk.write_text("nothing here\n")
    with pytest.raises(ValueError, match="no 'each scene' section"):
        compare_plans.verdicts(junk)
    assert compare_plans.main([str(junk), str(junk)]) == 2          # a message, not a traceback
    assert compare_plans.main([str(tmp_path / "missing.txt"), str(junk)]) == 2
    a = _output(tmp_path, "a.txt", [True, False])
    b = _output(tmp_path, "b.txt", [True, False, True])
    assert compare_plans.main([str(a), str(b)]) == 2
