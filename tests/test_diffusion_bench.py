"""`bench edm` runs end to end at a tiny size and writes the JSON the README documents."""
import json

import pytest

from ttlib.bench import edm


def test_bench_edm_tiny(tmp_path, capsys):
    out = tmp_path / "edm.json"
    assert edm.main(["--samples", "400", "--train-steps", "20", "--no-progress", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert set(res) == {"exact_mixture", "trained_toy", "meta"}
    for section in ("exact_mixture", "trained_toy"):
        for name in ("heun_18", "euler_18", "heun_35", "euler_35", "heun_churn_18", "heun_churn_35"):
            row = res[section][name]
            assert set(row) >= {"nfe", "mean_err", "std_err", "sliced_w"}
    assert res["exact_mixture"]["heun_18"]["nfe"] == 35 == res["exact_mixture"]["euler_35"]["nfe"]
    assert res["exact_mixture"]["heun_35"]["std_err"] < 0.2  # 400 samples: only a sanity bound
    assert "heun_18" in capsys.readouterr().out


def test_bench_edm_refuses_too_few_samples():
    with pytest.raises(SystemExit):
        edm.main(["--samples", "5"])
