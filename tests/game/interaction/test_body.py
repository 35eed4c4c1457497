"""BodyFrame and Target coerce positions, refuse a wrong shape naming the field, and the bus adapter returns None
for a missing or malformed signal; the package's usage examples run."""
import doctest
import importlib

import numpy as np
import pytest

from game.interaction import BodyFrame, Target, body_from_signals


def test_positions_become_read_only_float_arrays():
    frame = BodyFrame(head_m=[0, 0, 1.6], shoulder_m=(0.2, 0, 1.4), hand_m=np.array([0, 1, 1]), time_s=2)
    assert frame.hand_m.dtype == float and frame.time_s == 2.0 and frame.valid
    with pytest.raises(ValueError):
        frame.hand_m[0] = 5.0
    assert not BodyFrame([0, 0, np.nan], [0, 0, 0], [0, 0, 0], 0.0).valid


@pytest.mark.parametrize("bad", [[0, 1], "abc", None, [[0, 1, 2], [3, 4, 5]]])
def test_a_position_that_is_not_three_numbers_is_refused_naming_the_field(bad):
    with pytest.raises(ValueError, match="BodyFrame.hand_m must be three numbers"):
        BodyFrame(head_m=[0, 0, 1.6], shoulder_m=[0, 0, 1.4], hand_m=bad, time_s=0.0)
    with pytest.raises(ValueError, match="Target 'play'.centre_m"):
        Target("play", bad, 0.1)


def test_body_from_the_bus_signals():
    values = {"head.pos_m": (0, 0, 1.6), "shoulder.left.pos_m": (-0.2, 0, 1.4), "hand.left.pos_m": (-0.2, 0.4, 1.3)}
    frame = body_from_signals(values, side="left", time_s=3.0)
    assert frame is not None and frame.hand_m[1] == 0.4 and frame.time_s == 3.0
    assert body_from_signals(values, side="right") is None                          # no right arm on the bus
    assert body_from_signals({**values, "hand.left.pos_m": "lost"}, side="left") is None
    with pytest.raises(ValueError, match="side"):
        body_from_signals(values, side="middle")


@pytest.mark.parametrize("name", ["game.interaction", "game.interaction.body", "game.interaction.filters",
                                  "game.interaction.dwell", "game.interaction.techniques",
                                  "game.interaction.simulated_hand"])
def test_docstring_examples_run(name):
    failures, tried = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert tried > 0 and failures == 0


def test_the_library_needs_no_panda3d():
    import subprocess
    import sys
    code = ("import sys, game.interaction, game.interaction.simulated_hand; "
            "sys.exit(int(any(m.split('.')[0] in ('panda3d', 'direct') for m in sys.modules)))")
    assert subprocess.run([sys.executable, "-c", code], timeout=600).returncode == 0      # a hang guard only
