"""``python -m ttlib ...``: the course's command line.

  demo [--seed S] ...    "put this there": one held-out scene, a plan, DiVA doing it (a GIF, a JSON)
  data record ...        record expert demonstrations; generic motion (--kind motion); perturbed demos (--kind perturbed)
  bench NAME ...         a benchmark: sim, edm, vdm, align, ablations, rollouts, labeling
  reproduce [--stages]   the course's main job: every stage, in order
  course build|check     write notebooks/ from solutions/, or check it is up to date
  doctor                 what this setup has and lacks
"""
from __future__ import annotations

import importlib
import sys

BENCHES = {
    "sim": "ttlib.bench.sim",
    "edm": "ttlib.bench.edm",
    "vdm": "ttlib.bench.vdm",
    "align": "ttlib.bench.align",
    "rollouts": "ttlib.bench.rollouts",
    "labeling": "ttlib.bench.labeling",
    "ablations": "ttlib.bench.ablations",
}


def _usage(code: int = 2) -> int:
    print(__doc__.strip())
    return code


def _bench(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: python -m ttlib bench {" + ",".join(BENCHES) + "} [options]")
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in BENCHES:
        print(f"unknown benchmark {name!r}; choose one of {sorted(BENCHES)}", file=sys.stderr)
        return 2
    try:
        module = importlib.import_module(BENCHES[name])
    except ModuleNotFoundError as err:
        print(f"benchmark {name!r} is not built yet ({err})", file=sys.stderr)
        return 2
    if not any(a in ("-h", "--help") for a in rest):
        from .bench import warn_if_busy
        warn_if_busy(f"bench {name}")
    return int(module.main(rest) or 0)


def _course(argv: list[str]) -> int:
    from . import course

    if argv == ["build"]:
        written = course.build()
        for path in written:
            print("wrote", path.relative_to(course.REPO_ROOT))
        print(f"notebooks/ is up to date ({len(list(course.NOTEBOOKS.glob('*.ipynb')))} notebooks)")
        return 0
    if argv == ["check"]:
        stale = course.stale_notebooks()
        dirty = course.notebooks_with_outputs()
        for name in stale:
            print(f"stale: notebooks/{name} (run: python -m ttlib course build)")
        for name in dirty:
            print(f"carries outputs: {name} (run: python -m ttlib course build)")
        return 1 if (stale or dirty) else 0
    print("usage: python -m ttlib course {build|check}")
    return 2


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        return _usage(0 if argv else 2)
    cmd, rest = argv[0], argv[1:]
    if cmd == "data":
        if rest[:1] != ["record"]:
            print("usage: python -m ttlib data record --episodes N --seeds A:B --out DIR --workers W")
            return 2
        from .sim.recorder import main_record

        return int(main_record(rest[1:]) or 0)
    if cmd == "demo":
        from .demo import main as demo_main

        return int(demo_main(rest) or 0)
    if cmd == "bench":
        return _bench(rest)
    if cmd == "course":
        return _course(rest)
    if cmd == "doctor":
        from .doctor import main as doctor_main

        return int(doctor_main(rest) or 0)
    if cmd == "reproduce":
        from .reproduce import main as reproduce_main

        return int(reproduce_main(rest) or 0)
    print(f"unknown command {cmd!r}", file=sys.stderr)
    return _usage(2)


if __name__ == "__main__":
    sys.exit(main())
