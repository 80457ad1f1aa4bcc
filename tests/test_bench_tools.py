"""What every benchmark records beside its figures: how much CPU time the host stole, and whether
another process keeps the cores busy."""
import pytest


def test_steal_fraction_reads_proc_stat_or_says_none():
    from ttlib.bench import cpu_times, steal_fraction
    assert steal_fraction(None) is None
    assert steal_fraction((100, 10), (200, 30)) == pytest.approx(0.2)
    assert steal_fraction((100, 10), (100, 10)) is None      # no time passed: no fraction
    now = cpu_times()
    if now is not None:                                      # Linux: a fraction in [0, 1]
        f = steal_fraction((now[0] - 1000, now[1]), now)
        assert 0.0 <= f <= 1.0


def test_busy_cores_counts_other_processes_and_warns_above_the_threshold(capsys, monkeypatch):
    """warn_if_busy: the share of busy ticks times the core count, a warning only above the threshold."""
    import os

    from ttlib.bench import busy_cores, warn_if_busy

    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    readings = iter([(100, 100), (200, 100)])                 # 100 busy, 0 idle ticks: 2 cores busy
    assert busy_cores(0.0, sample=lambda: next(readings)) == pytest.approx(2.0)
    assert busy_cores(0.0, sample=lambda: None) is None        # off Linux: no reading
    quiet = iter([(100, 100), (110, 190)])                     # 10 busy of 100: 0.2 cores
    assert warn_if_busy("bench x", seconds=0.0, sample=lambda: next(quiet)) == pytest.approx(0.2)
    assert capsys.readouterr().err == ""
    busy = iter([(100, 100), (180, 120)])                      # 80 busy of 100: 1.6 cores
    assert warn_if_busy("bench x", seconds=0.0, sample=lambda: next(busy)) == pytest.approx(1.6)
    assert "1.6 of this machine's cores busy" in capsys.readouterr().err
