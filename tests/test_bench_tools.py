"""What every benchmark records beside its figures: how much CPU time the host stole."""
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
