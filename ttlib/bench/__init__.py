"""ttlib.bench: the course's benchmarks (`python -m ttlib bench NAME`)."""
import json
from pathlib import Path


def write_json(path, result: dict) -> Path:
    """Write a benchmark's result as JSON (creating the folder), the file `--json` names."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1) + "\n")
    return path


def cpu_times() -> tuple[int, int] | None:
    """(all CPU time, stolen CPU time) in clock ticks since boot, from /proc/stat; None off Linux.

    "Steal" is time the hypervisor gave this virtual machine's CPUs to another guest: on a shared
    cloud host it can slow a benchmark by half without any process of ours showing it.
    """
    try:
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    # user nice system idle iowait irq softirq steal [guest guest_nice, already inside user / nice]
    return sum(fields[:8]), (fields[7] if len(fields) > 7 else 0)


def steal_fraction(start: tuple[int, int] | None, end: tuple[int, int] | None = None) -> float | None:
    """The share of CPU time stolen by the host between two :func:`cpu_times` readings."""
    end = end if end is not None else cpu_times()
    if start is None or end is None or end[0] <= start[0]:
        return None
    return (end[1] - start[1]) / (end[0] - start[0])
