"""Tiny helper to write a solution notebook from a list of (kind, source) cells.

Used by the per-notebook scripts in tools/ (the solution notebooks are the source of truth; these
scripts are how the course's authors draft them).
"""
import sys
from pathlib import Path

import nbformat


def write(path, cells):
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    out = []
    for kind, src in cells:
        src = src.strip("\n")
        out.append(nbformat.v4.new_markdown_cell(src) if kind == "md" else nbformat.v4.new_code_cell(src))
    for i, c in enumerate(out):
        c["id"] = f"c{i:03d}"
    nb.cells = out
    Path(path).write_text(nbformat.writes(nb))
    print("wrote", path, len(out), "cells", file=sys.stderr)
