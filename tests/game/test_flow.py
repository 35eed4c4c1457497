"""The game flow follows Fig. 7.3 and refuses everything else without crashing."""
import itertools
import logging

import pytest

from game.flow import TRANSITIONS, GameFlow

STATES = ["Ship", "Island", "MiniGame", "Results", "Configure", "Inventory", "Progress", "Calibration"]


class Stage:
    def __init__(self):
        self.shown, self.hidden = [], 0

    def show(self, scene, **kwargs):
        self.shown.append((scene, kwargs))

    def hide(self):
        self.hidden += 1


def flow_in(state):
    """A flow brought to ``state`` through legal moves only."""
    paths = {"Ship": [], "Island": ["Island"], "MiniGame": ["Island", "MiniGame"],
             "Results": ["Island", "MiniGame", "Results"], "Configure": ["Configure"], "Inventory": ["Inventory"],
             "Progress": ["Progress"], "Calibration": ["Configure", "Calibration"]}
    flow = GameFlow(Stage())
    assert flow.go("Ship")
    for step in paths[state]:
        assert flow.go(step)
    assert flow.state == state
    return flow


def test_starts_on_the_ship():
    stage = Stage()
    flow = GameFlow(stage)
    assert flow.go("Ship")
    assert stage.shown == [("ship", {})]


@pytest.mark.parametrize("source,target", [(s, t) for s in STATES for t in TRANSITIONS[s]])
def test_every_whitelisted_transition_is_taken(source, target):
    flow = flow_in(source)
    assert flow.go(target, game="x")
    assert flow.state == target
    assert flow.stage.shown[-1][0] == target.lower().replace("minigame", "minigame")


@pytest.mark.parametrize("source,target", [(s, t) for s, t in itertools.product(STATES, STATES)
                                           if t not in TRANSITIONS[s]])
def test_every_other_transition_is_refused_with_a_reason(source, target, caplog):
    flow = flow_in(source)
    shown_before = len(flow.stage.shown)
    with caplog.at_level(logging.WARNING):
        assert not flow.go(target)
    assert flow.state == source
    assert len(flow.stage.shown) == shown_before
    assert f"refused {source} -> {target}" in flow.refusals[-1]
    assert "refused" in caplog.text


def test_the_figure_7_3_round_trip():
    flow = GameFlow(Stage())
    for state in ["Ship", "Island", "MiniGame", "Results", "MiniGame", "Results", "Island", "Ship",
                  "Configure", "Ship", "Inventory", "Ship"]:
        assert flow.go(state), flow.refusals
    assert flow.refusals == []


def test_change_listener_sees_previous_and_new_state():
    changes = []
    flow = GameFlow(Stage(), on_change=lambda a, b, kw: changes.append((a, b, kw)))
    flow.go("Ship")
    flow.go("Island", travel_to="lantern_lift")
    assert changes == [("Off", "Ship", {}), ("Ship", "Island", {"travel_to": "lantern_lift"})]


def test_a_request_during_a_transition_is_refused_not_raised():
    class Reentrant(Stage):
        def show(self, scene, **kwargs):
            super().show(scene, **kwargs)
            if scene == "island":
                self.result = flow.go("MiniGame")

    stage = Reentrant()
    flow = GameFlow(stage)
    flow.go("Ship")
    assert flow.go("Island")
    assert stage.result is False
    assert flow.state == "Island"
