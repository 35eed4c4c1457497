"""The autoplay tour chooses with the body once: on its last results screen the scripted patient raises the arm at
"Sail to the ship" and holds it until the dwell ring is full (a screenshot half-way), so the tour proves the body
pointer on the default rig, through the simulated tracker and the real skeleton tracking."""
import pytest
from panda3d.core import PNMImage

from input_plugins.capture.controls import SimulatorControls

pytestmark = [pytest.mark.autoplay, pytest.mark.xdist_group("full_autoplay")]


@pytest.fixture
def tour(full_autoplay):
    if not hasattr(SimulatorControls, "request_point"):
        pytest.skip("SimulatorControls.request_point is missing: the scripted patient cannot point yet")
    return full_autoplay


def test_the_last_results_screen_is_chosen_by_the_body(tour):
    choices = [e for e in tour.events() if e["kind"] == "body_choice"]
    assert [(c["scene"], c["choice"]) for c in choices] == [("results", "ship")], choices
    assert choices[0]["technique"] == "virtual_hand" and choices[0]["arm"] == "right"


def bottom_right(path):
    image = PNMImage()
    assert image.read(str(path)), path
    width, height = image.getXSize(), image.getYSize()
    return [image.getXel(x, y) for x in range(width // 2, width, 4) for y in range(int(height * 0.85), height, 4)]


def test_the_dwell_ring_is_in_a_screenshot(tour):
    """Half-way through the dwell, "Sail to the ship" is highlighted and its ring drawn: the bottom right of the
    screen differs from the same results screen before the arm rose."""
    [dwell] = list(tour.shots.glob("results-dwell-*.png"))
    number = int(dwell.stem.rsplit("-", 1)[1])
    before = next(p for p in tour.shots.glob("results-*.png") if int(p.stem.rsplit("-", 1)[1]) == number - 1)
    changed = sum(1 for a, b in zip(bottom_right(before), bottom_right(dwell), strict=True)
                  if max(abs(u - v) for u, v in zip(a, b, strict=True)) > 0.3)
    assert changed > 100, changed
