"""notebooks/ is generated from solutions/, and committed notebooks carry no outputs."""
import json

import nbformat
import pytest

from ttlib import course


def test_solution_block_becomes_an_indented_stub():
    src = "def f(x):\n    ### BEGIN SOLUTION\n    y = x + 1\n    return y\n    ### END SOLUTION\n\nprint(1)"
    out = course.strip_solutions(src)
    assert "y = x + 1" not in out
    assert "    raise NotImplementedError" in out
    ns = {}
    exec(out, ns)  # still valid Python
    with pytest.raises(NotImplementedError):
        ns["f"](1)


def test_unbalanced_markers_are_errors():
    with pytest.raises(ValueError, match="never closed"):
        course.strip_solutions("### BEGIN SOLUTION\nx = 1")
    with pytest.raises(ValueError, match="without BEGIN"):
        course.strip_solutions("x = 1\n### END SOLUTION")


def test_build_writes_exercises_and_strips_outputs(tmp_path):
    sol, nbs = tmp_path / "solutions", tmp_path / "notebooks"
    sol.mkdir()
    nb = nbformat.v4.new_notebook()
    cell = nbformat.v4.new_code_cell("def g():\n    ### BEGIN SOLUTION\n    return 3\n    ### END SOLUTION")
    cell.outputs = [nbformat.v4.new_output("stream", text="hi")]
    cell.execution_count = 4
    nb.cells = [nbformat.v4.new_markdown_cell("# t"), cell]
    (sol / "00_t.ipynb").write_text(json.dumps(nb))
    assert course.stale_notebooks(sol, nbs) == ["00_t.ipynb"]
    course.build(sol, nbs)
    assert course.stale_notebooks(sol, nbs) == []
    assert course.notebooks_with_outputs(sol, nbs) == []
    ex = json.loads((nbs / "00_t.ipynb").read_text())
    assert "return 3" not in "".join(ex["cells"][1]["source"])
    # A hand edit of notebooks/ makes it stale again.
    (nbs / "00_t.ipynb").write_text((nbs / "00_t.ipynb").read_text().replace("# t", "# edited"))
    assert course.stale_notebooks(sol, nbs) == ["00_t.ipynb"]


def test_committed_notebooks_are_up_to_date():
    stale = course.stale_notebooks()
    assert not stale, f"notebooks/ is stale for {stale}: run `python -m ttlib course build`"


def test_committed_notebooks_carry_no_outputs():
    dirty = course.notebooks_with_outputs(course.SOLUTIONS, course.NOTEBOOKS)
    assert not dirty, f"these notebooks carry outputs: {dirty}; run `python -m ttlib course build`"


def test_every_exercise_is_followed_by_a_check():
    for path in sorted(course.SOLUTIONS.glob("*.ipynb")):
        cells = json.loads(path.read_text())["cells"]
        for i, cell in enumerate(cells):
            if cell["cell_type"] == "code" and course.BEGIN in "".join(cell["source"]):
                later = "".join("".join(c["source"]) for c in cells[i + 1:i + 3] if c["cell_type"] == "code")
                assert "checks." in later, f"{path.name} cell {i}: an exercise without a check after it"


def test_notebook_size_counts_words_and_exercises(tmp_path):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell("# two words"),
                nbformat.v4.new_code_cell("x = 1\n### BEGIN SOLUTION\ny = 2\n### END SOLUTION"),
                nbformat.v4.new_code_cell("print(x)")]
    (tmp_path / "n.ipynb").write_text(json.dumps(nb))
    size = course.notebook_size(tmp_path / "n.ipynb")
    assert size == {"words": 16, "markdown_words": 3, "code_words": 13, "exercises": 1}


def test_every_notebook_fits_a_sitting():
    for path in sorted(course.SOLUTIONS.glob("*.ipynb")):
        size = course.notebook_size(path)
        assert size["words"] <= course.MAX_WORDS, (
            f"{path.name}: {size['words']} words of text, over {course.MAX_WORDS}: split it (as 02 and 02b are)")
        assert size["exercises"] <= course.MAX_EXERCISES, (
            f"{path.name}: {size['exercises']} exercises, over {course.MAX_EXERCISES}: split it or drop some")


def test_no_cell_holds_a_control_character():
    # why: a LaTeX "\big" and "\frac" written through a non-raw string became a backspace and a
    # form feed, and Jupyter drew the equation broken
    for path in sorted(course.SOLUTIONS.glob("*.ipynb")) + sorted(course.NOTEBOOKS.glob("*.ipynb")):
        for i, cell in enumerate(json.loads(path.read_text())["cells"]):
            bad = sorted({hex(ord(ch)) for ch in "".join(cell["source"]) if ord(ch) < 32 and ch not in "\n\t"})
            assert not bad, f"{path.name} cell {i} holds control characters {bad}"
