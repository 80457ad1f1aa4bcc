"""ttlib.bench: the course's benchmarks (`python -m ttlib bench NAME`)."""
import json
from pathlib import Path


def write_json(path, result: dict) -> Path:
    """Write a benchmark's result as JSON (creating the folder), the file `--json` names."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1) + "\n")
    return path
