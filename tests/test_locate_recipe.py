"""The laptop profile's V+L locator recipe (vdm.stage1_locate): its shape is pinned, because
`reproduce` must make the shipped checkpoint from it and a regrouping of its phases must not change it."""
from ttlib import config


def test_laptop_locate_recipe_shape():
    legs = config.profile_dict("laptop")["vdm"]["stage1_locate"]
    assert len(legs) == 19
    assert sum(leg["steps"] for leg in legs) == 40_500
    assert legs[-1]["data"] == ("train", "train_second", "train_more", "train_extra", "train_more_second",
                                "train_wide", "train_twin", "train_twin_pair", "train_twin_second",
                                "train_twin_second_pair")


def test_laptop_locate_recipe_phases():
    legs = config.profile_dict("laptop")["vdm"]["stage1_locate"]
    # base locator, loss weights, stronger locator, faint blocks, colour twins: 6 + 5 + 3 + 3 + 2
    assert [leg["locator_weight"] for leg in legs] == [0.2] * 11 + [1.0] * 8
    assert [leg.get("motion_weight", 0.0) for leg in legs[:6]] == [0.0] * 6
    assert all(leg.get("block_contrast", False) for leg in legs[-5:])
    assert not any(leg.get("block_contrast", False) for leg in legs[:-5])
    assert [leg.get("twin_oversample", 1.0) for leg in legs[-2:]] == [2.0, 1.0]
    assert not legs[0]["locator_diffuse"] and all(leg["locator_diffuse"] for leg in legs[1:])
    assert all(leg["modes"] == ("VL",) for leg in legs)
