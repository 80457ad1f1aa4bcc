"""Ship one more locator leg of the V+L video model over data_samples/checkpoints/vdm_VL: how
every locator leg of the laptop recipe (ttlib.config, vdm.stage1_locate) was shipped.

    python tools/ship_vl_leg.py RUN_DIR --log LOG --note "a leg with --end-weight 3"

RUN_DIR is a `tools/vl_continue_run.py` run folder that went on from the shipped model (its
checkpoint.pt; with --init the shipped run's folder, without it the shipped file as it was at the
run's git commit), LOG that run's output (its last line: "done WALL LOSS locator (last 100) X ...").
The shipped metrics are carried over and extended: the leg's wall time is appended to
``locator_leg_wall_time_s``, ``train_wall_time_s`` becomes stage 1 and stage1_long plus every leg,
and ``locator_legs`` gains the note. The export is `ttlib.reproduce.export_checkpoint` and
`ttlib.train.update_metrics`, the calls `python -m ttlib reproduce` makes when it ships a stage.
Earlier sessions did this with a throwaway script; this one keeps the provenance step in the repo.
"""
from __future__ import annotations

import argparse
import json
import re
from pathlib import Path


def read_done_line(log: Path) -> dict:
    """The wall time and the last-100 losses from a `vl_continue_run.py` log's "done" line."""
    text = log.read_text(errors="replace").replace("\r", "\n")
    lines = [ln for ln in text.splitlines() if ln.startswith("done ")]
    if not lines:
        raise ValueError(f"{log} has no 'done' line: did the run finish?")
    words = lines[-1].split()
    return {"wall": float(words[1]), "loss": float(words[2]),
            "locator": float(words[words.index("locator") + 3])}


def _flag(command: list, name: str):
    """The value after ``name`` in a recorded command line, or None."""
    return command[command.index(name) + 1] if name in command else None


def _shipped_unchanged_since(commit, folder: Path) -> bool:
    """Whether ``folder`` (the shipped checkpoint) is what it was at ``commit``, uncommitted changes
    included (a leg run without --init starts from the shipped file itself)."""
    import subprocess

    if not commit:
        return False
    res = subprocess.run(["git", "diff", "--quiet", commit, "--", str(folder)], cwd=folder, check=False)
    return res.returncode == 0


def main() -> None:
    from ttlib import config
    from ttlib.reproduce import export_checkpoint
    from ttlib.train import update_metrics

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--log", type=Path, required=True)
    ap.add_argument("--note", required=True, help="what this leg adds, for the metrics' locator_legs")
    args = ap.parse_args()
    target = config.DATA_SAMPLES / "checkpoints" / "vdm_VL" / "checkpoint.pt"
    shipped = json.loads(target.with_suffix(".json").read_text())
    old = shipped["metrics"]
    run = json.loads((args.run / "checkpoint.json").read_text())
    # the leg must go on from the shipped weights, or the metrics would skip a leg's wall time
    init = _flag(run["command"], "--init")
    shipped_run = _flag(shipped["command"], "--run-name")
    if init is None:   # started from the shipped file itself: it must not have changed since
        if not _shipped_unchanged_since(run.get("git_commit"), target.parent):
            raise SystemExit(f"{args.run} started from the shipped checkpoint of commit "
                             f"{run.get('git_commit')}, and {target.parent} has changed since")
    elif shipped_run is None or Path(init).parent.name != shipped_run:
        raise SystemExit(f"{args.run} started from {init}, not from the shipped model's run "
                         f"(runs/vdm/{shipped_run}): ship the legs in between first")
    done = read_done_line(args.log)
    legs = [*old["locator_leg_wall_time_s"], round(done["wall"], 1)]
    export_checkpoint(args.run / "checkpoint.pt", target)
    metrics = {**old, "locator_leg_wall_time_s": legs,
               "train_wall_time_s": round(old["stage1_and_long_wall_time_s"] + sum(legs), 1),
               "final_loss_mean_100": round(done["loss"], 4),
               "locator_loss_mean_100": round(done["locator"], 4),
               "locator_legs": f"{re.sub(r'; [0-9]+ legs in all', '', old['locator_legs'])}; then {args.note}; "
                               f"{len(legs)} legs in all"}
    update_metrics(target, metrics)
    print(json.dumps(metrics, indent=1))


if __name__ == "__main__":
    main()
