"""Notebook tooling: notebooks/ is generated from solutions/.

In a solution notebook, an exercise's answer sits between two lines ``### BEGIN SOLUTION`` and
``### END SOLUTION`` inside a code cell. ``python -m ttlib course build`` writes the exercise
version to notebooks/, each such block replaced by a stub that raises NotImplementedError (with the
block's indentation, so a function body stays a valid body). Outputs are stripped from both.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

from .config import REPO_ROOT

SOLUTIONS = REPO_ROOT / "solutions"
NOTEBOOKS = REPO_ROOT / "notebooks"
BEGIN, END = "### BEGIN SOLUTION", "### END SOLUTION"
STUB = 'raise NotImplementedError("exercise: replace this line with your code")'
_BEGIN_RE = re.compile(r"^(\s*)### BEGIN SOLUTION\s*$")


def strip_solutions(source: str, where: str = "cell") -> str:
    """Replace every BEGIN/END SOLUTION block in ``source`` by an indented stub."""
    out, inside, indent = [], False, ""
    for lineno, line in enumerate(source.split("\n"), 1):
        m = _BEGIN_RE.match(line)
        if m:
            if inside:
                raise ValueError(f"{where}: line {lineno}: BEGIN SOLUTION inside another block")
            inside, indent = True, m.group(1)
            out.append(f"{indent}{STUB}")
            continue
        if line.strip() == END:
            if not inside:
                raise ValueError(f"{where}: line {lineno}: END SOLUTION without BEGIN")
            inside = False
            continue
        if not inside:
            out.append(line)
    if inside:
        raise ValueError(f"{where}: BEGIN SOLUTION is never closed")
    return "\n".join(out)


def clean_notebook(nb: dict) -> dict:
    """The notebook without outputs, execution counts or per-run metadata."""
    nb = json.loads(json.dumps(nb))
    for cell in nb.get("cells", []):
        if cell.get("cell_type") == "code":
            cell["outputs"] = []
            cell["execution_count"] = None
        md = cell.get("metadata", {})
        for key in ("execution", "collapsed", "scrolled"):
            md.pop(key, None)
    nb.get("metadata", {}).pop("widgets", None)
    return nb


def _source(cell) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else src


def exercise_version(nb: dict, name: str = "notebook") -> dict:
    """The learner's version of a solution notebook."""
    nb = clean_notebook(nb)
    for i, cell in enumerate(nb["cells"]):
        if cell.get("cell_type") == "code" and BEGIN in _source(cell):
            cell["source"] = strip_solutions(_source(cell), f"{name} cell {i}")
    return nb


def dumps(nb: dict) -> str:
    return json.dumps(nb, indent=1, ensure_ascii=False, sort_keys=True) + "\n"


def expected_notebooks(solutions: Path = SOLUTIONS) -> dict[str, str]:
    """File name -> the text notebooks/ should hold for it."""
    out = {}
    for path in sorted(solutions.glob("*.ipynb")):
        nb = json.loads(path.read_text())
        out[path.name] = dumps(exercise_version(nb, path.name))
    return out


def build(solutions: Path = SOLUTIONS, notebooks: Path = NOTEBOOKS, clean_sources: bool = True) -> list[Path]:
    """Write notebooks/ from solutions/ (and strip outputs from solutions/ too)."""
    notebooks.mkdir(exist_ok=True)
    written = []
    expected = expected_notebooks(solutions)
    for name, text in expected.items():
        target = notebooks / name
        if not target.exists() or target.read_text() != text:
            target.write_text(text)
            written.append(target)
        if clean_sources:
            src = solutions / name
            cleaned = dumps(clean_notebook(json.loads(src.read_text())))
            if src.read_text() != cleaned:
                src.write_text(cleaned)
                written.append(src)
    for stale in notebooks.glob("*.ipynb"):
        if stale.name not in expected:
            stale.unlink()
            written.append(stale)
    return written


def stale_notebooks(solutions: Path = SOLUTIONS, notebooks: Path = NOTEBOOKS) -> list[str]:
    """Names in notebooks/ that differ from what ``build`` would write (missing or extra too)."""
    expected = expected_notebooks(solutions)
    bad = [n for n, text in expected.items()
           if not (notebooks / n).exists() or (notebooks / n).read_text() != text]
    bad += [p.name for p in notebooks.glob("*.ipynb") if p.name not in expected]
    return sorted(bad)


# A notebook a learner can finish in a sitting: about 5,000 words of text and about 10 exercises.
MAX_WORDS, MAX_EXERCISES = 5500, 10


def notebook_size(path: Path) -> dict:
    """A solution notebook's length: ``words`` (whitespace-separated, markdown and code cells),
    ``markdown_words``, ``code_words`` and ``exercises`` (code cells holding a BEGIN SOLUTION block)."""
    cells = json.loads(Path(path).read_text())["cells"]
    count = lambda kind: sum(len(_source(c).split()) for c in cells if c.get("cell_type") == kind)
    md, code = count("markdown"), count("code")
    exercises = sum(1 for c in cells if c.get("cell_type") == "code" and BEGIN in _source(c))
    return {"words": md + code, "markdown_words": md, "code_words": code, "exercises": exercises}


def notebooks_with_outputs(*folders: Path) -> list[str]:
    """Committed notebooks that still carry outputs or execution counts."""
    bad = []
    for folder in folders or (SOLUTIONS, NOTEBOOKS):
        for path in sorted(Path(folder).glob("*.ipynb")):
            nb = json.loads(path.read_text())
            for cell in nb.get("cells", []):
                if cell.get("cell_type") == "code" and (cell.get("outputs") or cell.get("execution_count")):
                    bad.append(str(path.relative_to(REPO_ROOT)) if path.is_relative_to(REPO_ROOT) else str(path))
                    break
    return bad
