"""ttlib.bench: the course's benchmarks (`python -m ttlib bench NAME`)."""
import json
from pathlib import Path


def write_json(path, result: dict) -> Path:
    """Write a benchmark's result as JSON (creating the folder), the file `--json` names."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1) + "\n")
    return path


def earlier_result(path) -> dict | None:
    """The result a ``--json`` file already holds (None when there is none yet)."""
    path = Path(path)
    return json.loads(path.read_text()) if path.exists() else None


def same_scenes(old: dict | None, new: dict) -> bool:
    """Whether two results planned the same scenes with the same sampler steps, so that the rows
    of one may fill the table of the other (``bench align``, ``bench ablations``)."""
    return old is not None and all(old.get(k) == new[k] for k in ("in_distribution_seeds", "ood_seeds",
                                                                    "sampler_steps"))


def cpu_times() -> tuple[int, int] | None:
    """(all CPU time, stolen CPU time) in clock ticks since boot, from /proc/stat; None off Linux.

    "Steal" is time the hypervisor gave this virtual machine's CPUs to another guest: on a shared
    cloud host it can slow a benchmark by half without any process of ours showing it.
    """
    fields = _proc_stat()
    if fields is None:
        return None
    # user nice system idle iowait irq softirq steal [guest guest_nice, already inside user / nice]
    return sum(fields[:8]), (fields[7] if len(fields) > 7 else 0)


def _proc_stat() -> list[int] | None:
    """The all-CPU line of /proc/stat, in clock ticks since boot; None off Linux."""
    try:
        with open("/proc/stat") as f:
            return [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None


def steal_fraction(start: tuple[int, int] | None, end: tuple[int, int] | None = None) -> float | None:
    """The share of CPU time stolen by the host between two :func:`cpu_times` readings."""
    end = end if end is not None else cpu_times()
    if start is None or end is None or end[0] <= start[0]:
        return None
    return (end[1] - start[1]) / (end[0] - start[0])


def _busy_idle() -> tuple[int, int] | None:
    """(busy, idle) clock ticks of all CPUs since boot, from /proc/stat; None off Linux."""
    fields = _proc_stat()
    if fields is None:
        return None
    idle = fields[3] + fields[4]   # idle + iowait
    return sum(fields[:7]) - idle, idle


def busy_cores(seconds: float = 1.0, sample=None) -> float | None:
    """How many cores other processes keep busy, measured over ``seconds`` while this one sleeps;
    None off Linux. ``sample`` (for tests) replaces the /proc/stat reader."""
    import os
    import time

    read = sample or _busy_idle
    start = read()
    time.sleep(seconds)
    end = read()
    if start is None or end is None:
        return None
    busy, idle = end[0] - start[0], end[1] - start[1]
    if busy + idle <= 0:
        return None
    return busy / (busy + idle) * (os.cpu_count() or 1)


def warn_if_busy(what: str, threshold: float = 0.5, seconds: float = 1.0, sample=None) -> float | None:
    """Print a warning (stderr) when other processes keep more than ``threshold`` cores busy before a
    timing starts: on 2 cores a second torch job halves every speed figure (two
    benchmark runs lost their timings to one). Returns :func:`busy_cores`' reading."""
    import sys

    cores = busy_cores(seconds, sample=sample)
    if cores is not None and cores > threshold:
        print(f"warning: other processes keep {cores:.1f} of this machine's cores busy; the times "
              f"{what} measures will be slower than on an idle machine", file=sys.stderr)
    return cores
