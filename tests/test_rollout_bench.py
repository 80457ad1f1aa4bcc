"""`python -m ttlib bench rollouts`: seeds of both test sets, the JSON, the table, clear errors."""
import json

import pytest

from ttlib import config
from ttlib.bench import rollouts as bench

TEST_SEED = config.seed_range("test")[0]


def test_seed_ranges_give_both_test_sets():
    seeds, flags = bench.choose_seeds(2)
    ood0 = config.seed_range("ood_test")[0]
    assert seeds == [TEST_SEED, TEST_SEED + 1, ood0, ood0 + 1]
    assert flags == [False, False, True, True]
    seeds, flags = bench.choose_seeds(2, range(10, 20))
    assert seeds == [10, 11, 10, 11] and flags == [False, False, True, True]
    seeds, _ = bench.choose_seeds(1, range(10, 20), range(50, 60))
    assert seeds == [10, 50]


def test_expert_row_json_and_table(tmp_path, capsys):
    out = tmp_path / "r.json"
    rc = bench.main(["--methods", "expert", "--episodes", "1", "--seeds", f"{TEST_SEED}:{TEST_SEED + 1}",
                     "--workers", "1", "--json", str(out)])
    assert rc == 0
    res = json.loads(out.read_text())
    row = res["rows"]["expert"]
    assert row["in_distribution"] == {"pick": 1.0, "place": 1.0, "episodes": 1}
    assert row["ood"]["episodes"] == 1 and res["seconds_per_episode"] > 0
    assert row["failure_modes"]["in_distribution"]["success"] == 1
    assert sum(row["failure_modes"]["ood"].values()) == 1
    assert row["yaw_control"] is None and "plan_cache" not in row   # the expert turns by itself, plans nothing
    out = capsys.readouterr().out
    assert "| Scripted expert (upper bound) | 100/100 | 100/100 | 1/1 | " in out
    assert "| Failure mode |" in out and "| Scripted expert (upper bound) | 0/0 | 0/0 |" in out


def test_bad_methods_and_missing_checkpoints_are_reported(tmp_path, capsys):
    assert bench.main(["--methods", "expert,act-vx"]) == 2
    assert "unknown methods ['act-vx']" in capsys.readouterr().err
    assert bench.main(["--methods", "diva-oracle", "--checkpoints", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert str(tmp_path / "diva" / "checkpoint.pt") in err and "--stages train_diva" in err
    with pytest.raises(SystemExit):
        bench.main(["--methods", "expert", "--yaw-control", "sideways"])
    assert "invalid choice: 'sideways'" in capsys.readouterr().err


def _result(rows: dict, ind="0:2", ood="10:12", max_steps=250) -> dict:
    return {"rows": rows, "in_distribution_seeds": ind, "ood_seeds": ood, "max_steps": max_steps,
            "checkpoints": {m: f"{m}.pt" for m in rows}, "video_checkpoints": {}, "wall_seconds": 1.0}


def test_a_new_row_joins_the_table_of_the_same_scenes():
    old = _result({"act-v": {"place": 0.1}, "act-vl": {"place": 0.2}})
    new = _result({"act-vl": {"place": 0.3}, "expert": {"place": 1.0}})
    out = bench.merge(old, new)
    # the re-run row replaces its old one, the other is kept, and the paper's order holds
    assert list(out["rows"]) == ["expert", "act-v", "act-vl"]
    assert out["rows"]["act-vl"] == {"place": 0.3} and out["rows"]["act-v"] == {"place": 0.1}
    assert out["checkpoints"] == {"act-v": "act-v.pt", "act-vl": "act-vl.pt", "expert": "expert.pt"}
    assert out["filled_from"] == ["act-v"]
    # other scenes, or another step limit: the earlier rows do not belong to this table
    assert bench.merge(_result({"act-v": {}}, ind="5:7"), new) is new
    assert bench.merge(_result({"act-v": {}}, max_steps=100), new) is new
    assert bench.merge(None, new) is new
