"""`python -m ttlib bench rollouts`: seeds of both test sets, the JSON, the table, clear errors."""
import json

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
    out = capsys.readouterr().out
    assert "| Scripted expert (upper bound) | 100/100 | 100/100 | 1/1 |" in out
    assert "| Failure mode |" in out and "| Scripted expert (upper bound) | 0/0 | 0/0 |" in out


def test_bad_methods_and_missing_checkpoints_are_reported(tmp_path, capsys):
    assert bench.main(["--methods", "expert,act-vx"]) == 2
    assert "unknown methods ['act-vx']" in capsys.readouterr().err
    assert bench.main(["--methods", "diva-oracle", "--checkpoints", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert str(tmp_path / "diva" / "checkpoint.pt") in err and "--stages train_diva" in err
