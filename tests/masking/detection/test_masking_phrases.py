import pytest

from lerobot_sdn.masking.detection.phrases import parse_phrases


@pytest.mark.parametrize(
    ("instruction", "phrases"),
    [
        ("put the carrot on the plate", ["carrot", "plate"]),
        ("Put the carrot on the plate.", ["carrot", "plate"]),
        ("pick up the red cube and place it in the bowl", ["red cube", "bowl"]),
        ("insert the peg into the socket", ["peg", "socket"]),
        ("transfer_cube", ["cube"]),
        ("put the cup in front of the plate", ["cup", "plate"]),
        ("take the lid off the pot", ["lid", "pot"]),
        ("pick up a bag of chips, then put it on top of the box", ["bag of chips", "box"]),
        ("move the block to the left of the bowl and the block to the plate", ["block", "bowl", "plate"]),
        ("open the drawer", ["drawer"]),
    ],
)
def test_parse(instruction, phrases):
    assert parse_phrases(instruction) == phrases


def test_parse_is_deterministic():
    assert parse_phrases("stack the green block on the red block") == ["green block", "red block"]


def test_nothing_left_raises_and_points_to_the_override():
    with pytest.raises(ValueError, match="--policy.sdn.masking.phrases"):
        parse_phrases("pick it up and put it down")
