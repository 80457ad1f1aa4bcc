import numpy as np
import pytest
import torch

from ttlib import checks


def reference(x):
    return x * 2


def stub(x):
    raise NotImplementedError("exercise")


def test_right_answer_passes(capsys):
    assert checks.check(lambda x: 2 * x, reference, [(torch.ones(3),), (np.arange(4.0),)], name="double")
    assert "✓ double" in capsys.readouterr().out


def test_stub_says_not_done_yet(capsys):
    assert checks.check(stub, reference, [(1.0,)], name="double") is False
    assert "not done yet" in capsys.readouterr().out


def test_wrong_answer_shows_the_difference():
    with pytest.raises(AssertionError) as err:
        checks.check(lambda x: x * 3, reference, [(torch.tensor([1.0, 2.0]),)], name="double")
    text = str(err.value)
    assert "double" in text and "expected 2" in text and "got 3" in text


def test_shape_and_none_are_explained():
    with pytest.raises(AssertionError, match="shape differs"):
        checks.check(lambda x: torch.zeros(2), reference, [(torch.zeros(3),)])
    with pytest.raises(AssertionError, match="forget to return"):
        checks.check(lambda x: None, reference, [(1.0,)])


def test_tuples_are_compared_item_by_item():
    ref = lambda s: (s, 2 * s)  # noqa: E731
    assert checks.check(lambda s: (s, 2 * s), ref, [(torch.tensor(1.5),)])
    with pytest.raises(AssertionError, match=r"at \[1\]"):
        checks.check(lambda s: (s, s), ref, [(torch.tensor(1.5),)])


def test_check_value(capsys):
    assert checks.check_value(0.5, 0.5, name="p")
    assert checks.check_value(lambda: stub(0), 1.0) is False
    with pytest.raises(AssertionError, match="p"):
        checks.check_value(0.4, 0.5, name="p")
