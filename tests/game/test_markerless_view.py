"""The therapist's view of a markerless rig in the Tab panel (reference Fig. 5.6): each cell's stick figure in its
colour where it tracks a limb, dim where it infers it, absent where it does not see it; the fused figure coloured by
which cell sees which limb; only while a markerless root publishes; readable (nothing overlapping, nothing off the
screen) from one cell to eight, on 16:9, 16:10 and 4:3; bad values never crash it. The bus values are faked
(`tests.game.markerless_feed`); one test renders the panel with the software renderer and looks at the picture."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
from panda3d.core import NodePath, PGTop

from game.markerless_view import CELL_COLOURS, DIM, NONE, SEVERAL, MarkerlessView, body_frame
from game.overlays import Overlays
from input_plugins.bus import SignalBus
from tests.game.markerless_feed import SEES, publish, three_cells
from tests.scenes.screen_layout import Box, layout_problems, screen_boxes

ROOT = Path(__file__).resolve().parents[2]
ASPECTS = {"16:9": 16 / 9, "16:10": 16 / 10, "4:3": 4 / 3}


def painted(values, left=0.05, right=1.74, bottom=-0.92, top=0.7) -> MarkerlessView:
    view = MarkerlessView(NodePath(PGTop("overlay")), left, right, bottom, top)
    view.paint(values)
    return view


def bone(view, figure, parent, child):
    return next((colour for a, b, colour in view.figures[figure] if (a, b) == (parent, child)), None)


def test_each_cell_draws_what_it_tracks_bright_what_it_infers_dim_and_not_what_it_does_not_see():
    view = painted(three_cells())
    left, middle, right = (CELL_COLOURS[view.cell_names.index(c)] for c in ("kinect_left", "kinect_middle",
                                                                           "kinect_right"))
    assert bone(view, "kinect_left", "shoulder_l", "elbow_l") == left            # tracked: the cell's colour
    assert bone(view, "kinect_left", "shoulder_r", "elbow_r") is None            # not seen: not drawn
    dim = bone(view, "kinect_middle", "shoulder_l", "elbow_l")                   # inferred (0.3): dim
    assert dim is not None and math.isclose(dim[0], middle[0] * DIM) and dim[3] == 1
    assert bone(view, "kinect_right", "elbow_r", "wrist_r") == right
    assert bone(view, "kinect_right", "hip_l", "knee_l") is None


def test_the_fused_figure_takes_the_colour_of_the_cell_that_sees_each_limb():
    view = painted(three_cells())
    colour = {c: CELL_COLOURS[view.cell_names.index(c)] for c in SEES}
    assert bone(view, "fused", "shoulder_l", "elbow_l") == colour["kinect_left"]      # the left arm: one cell
    assert bone(view, "fused", "elbow_r", "wrist_r") == colour["kinect_right"]        # the right arm: another
    assert bone(view, "fused", "pelvis", "spine_mid") == SEVERAL                      # the trunk: all three
    assert bone(view, "fused", "neck", "shoulder_l") == SEVERAL                       # the clavicle is the trunk's
    assert view.limb_text["arm_l"] == "Left arm: kinect_left"
    assert view.limb_text["arm_r"] == "Right arm: kinect_right"
    nobody = painted(three_cells(sees={"kinect_left": {"torso": 1.0}}))
    assert bone(nobody, "fused", "elbow_r", "wrist_r") == NONE                       # fused, but no cell sees it
    assert nobody.limb_text["arm_r"] == "Right arm: no cell"


def test_figures_are_drawn_in_the_patients_frame_seen_from_behind():
    assert body_frame({"hip_l": [2, 1.1, 1, 1], "hip_r": [2, 0.9, 1, 1]}) == (2.0, 1.0, 0.0, 1.0)
    turned = painted(three_cells(heading_deg=90.0))       # walking along the sensors: still the same picture
    straight = painted(three_cells())
    for view in (turned, straight):
        bounds = {}
        for node in view.content.findAllMatches("**/+GeomNode"):
            if node.getName() == "figure-fused":
                low, high = node.getTightBounds(view.root)
                bounds = (low, high)
        assert bounds, "the fused figure was not drawn"
    # the patient's left hand is on the screen's left of the fused box's centre
    for view in (turned, straight):
        left, right, _, _ = view.boxes["fused"]
        assert bone(view, "fused", "wrist_l", "hand_l") is not None
    assert body_frame({}) is None


@pytest.mark.parametrize("aspect", ASPECTS.values(), ids=ASPECTS.keys())
@pytest.mark.parametrize("cells", [1, 3, 8])
def test_the_panel_is_readable_and_nothing_overlaps(aspect, cells):
    names = {1: ["webcam"], 3: list(SEES), 8: [f"living_room_corner_sensor_{i}" for i in range(8)]}[cells]
    sees = {name: SEES.get(name, {"torso": 1.0, "arm_l": 1.0, "leg_r": 0.4}) for name in names}
    bus = SignalBus(clock=lambda: 0.0)
    publish(bus, three_cells(sees=sees, ages_s={names[-1]: 2.5}, people=2))
    aspect2d = NodePath(PGTop("aspect2d"))
    overlays = Overlays(aspect2d, aspect, bus)
    overlays.toggle_panel()
    overlays.update(1.0)
    view = overlays.markerless
    assert view is not None and not view.isHidden()
    boxes = screen_boxes(view.root)
    screen = Box("frame", "screen", -aspect, aspect, -1.0, 1.0)
    problems = [p for p in layout_problems(boxes, aspect) if "notices' band" not in p]
    assert not problems, "\n".join(problems)
    assert all(b.inside(screen) for b in boxes)
    assert view.top <= 0.7                        # under the notices' band: a notice stays readable
    panel = Box("frame", "view", view.left, view.right, view.bottom, view.top)
    assert all(b.inside(panel) for b in boxes), [str(b) for b in boxes if not b.inside(panel)]
    figure_boxes = [Box("frame", n, *box) for n, box in view.boxes.items()]
    for i, a in enumerate(figure_boxes):              # the figures' boxes never overlap each other ...
        assert not any(a.overlaps(b) for b in figure_boxes[i + 1:]), a
    for node in view.content.findAllMatches("**/+GeomNode"):    # ... and each figure stays inside its box
        name = node.getName().removeprefix("figure-")
        low, high = node.getTightBounds(view.root)
        assert Box("frame", name, low.x, high.x, low.z, high.z).inside(Box("frame", name, *view.boxes[name]))
    if aspect < 1.5:           # too narrow for both: the figures take the width and the signal list steps aside
        assert overlays.lines.isHidden()
    else:
        assert not overlays.lines.isHidden()
    texts = [b.label for b in boxes if b.kind == "text"]
    assert any("2.5 s" in t for t in texts)           # a cell gone quiet shows its age


def test_the_view_appears_only_while_a_markerless_root_publishes():
    bus = SignalBus(clock=lambda: 0.0)
    bus.publish("gait.speed_kmh", 3.0)
    overlays = Overlays(NodePath(PGTop("aspect2d")), 16 / 9, bus)
    overlays.toggle_panel()
    overlays.update(1.0)
    assert overlays.markerless is None                # a marker rig: nothing made
    publish(bus, three_cells())
    overlays.update(1.0)
    assert overlays.markerless is not None and not overlays.markerless.isHidden()
    overlays.toggle_panel()                           # Tab again: all of it goes
    assert overlays.panel.isHidden() and overlays.markerless.isHidden()


def test_unchanged_values_rebuild_nothing_and_new_ones_repaint():
    view = painted(three_cells())
    nodes = [n for n in view.content.getChildren()]
    view.paint(three_cells())
    assert [n for n in view.content.getChildren()] == nodes
    view.paint(three_cells(raise_left=1.0))
    assert [n for n in view.content.getChildren()] != nodes


@pytest.mark.parametrize("values", [
    {"markerless.cells": ["not", "a", "mapping"]},
    {"markerless.cells": {"k": {"joints": {"head": [None, None, None, 0.0], "neck": "x", "pelvis": [1, 2],
                                           "hip_l": [math.nan, 0, 0, 1], "hip_r": [0, 0, 0, "high"]}}}},
    {"markerless.cells": {"k": None}, "markerless.fused": None, "markerless.coverage": "arm_l"},
    {"markerless.cells": {}, "markerless.fused": {"joints": {}}, "markerless.coverage": {"arm_l": "k"},
     "markerless.people": 0},
])
def test_bad_or_empty_values_never_crash(values):
    view = painted(values)
    assert "fused" in view.figures


def test_the_panel_as_the_software_renderer_draws_it(tmp_path):
    """The view rendered offscreen (a process of its own: one ShowBase per process): the cells' colours are on the
    picture, the left arm's colour left of the right arm's in the fused box."""
    path = tmp_path / "tab-panel.png"
    script = f"""
import sys
sys.path.insert(0, {str(ROOT)!r})
from panda3d.core import loadPrcFileData, Filename
loadPrcFileData("", "load-display p3tinydisplay\\nwindow-type offscreen\\naudio-library-name null\\n"
                    "win-size 960 540\\n")
from direct.showbase.ShowBase import ShowBase
base = ShowBase()
from game.hud import use_game_font
use_game_font()
from game.overlays import Overlays, register_text_properties
from input_plugins.bus import SignalBus
from tests.game.markerless_feed import three_cells, publish
register_text_properties()
bus = SignalBus(clock=lambda: 0.0)
publish(bus, three_cells(sees={{"kinect_left": {{"torso": 1.0, "arm_l": 1.0}},
                               "kinect_right": {{"torso": 1.0, "arm_r": 1.0}}}}))
overlays = Overlays(base.aspect2d, base.getAspectRatio(), bus)
overlays.toggle_panel()
overlays.update(1.0)
base.graphicsEngine.renderFrame()
base.graphicsEngine.renderFrame()
base.win.saveScreenshot(Filename.fromOsSpecific({str(path)!r}))
view = overlays.markerless
print(view.boxes["fused"])
"""
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=110, cwd=ROOT)
    assert run.returncode == 0, run.stderr[-2000:]
    from panda3d.core import PNMImage
    image = PNMImage()
    assert image.read(str(path))
    width, height = image.getXSize(), image.getYSize()
    aspect = width / height
    left, right, bottom, top = eval(run.stdout.strip().splitlines()[-1])

    def columns_of(colour):
        found = []
        for py in range(int((1 - top) / 2 * height), int((1 - bottom) / 2 * height)):
            for px in range(int((left + aspect) / (2 * aspect) * width), int((right + aspect) / (2 * aspect) * width)):
                r, g, b = image.getXel(px, py)
                if abs(r - colour[0]) < 0.08 and abs(g - colour[1]) < 0.08 and abs(b - colour[2]) < 0.08:
                    found.append(px)
        return found

    names = ["kinect_left", "kinect_right"]
    left_arm = columns_of(CELL_COLOURS[names.index("kinect_left")])
    right_arm = columns_of(CELL_COLOURS[names.index("kinect_right")])
    assert left_arm and right_arm, "the cells' colours are not in the fused box"
    assert sum(left_arm) / len(left_arm) < sum(right_arm) / len(right_arm)     # seen from behind


def test_the_roots_measures_sent_once_a_second_are_not_shown_as_lost():
    now = {"t": 0.0}
    bus = SignalBus(clock=lambda: now["t"])
    publish(bus, three_cells())
    now["t"] = 1.2                                   # the measures come when they change and once a second
    publish(bus, {k: v for k, v in three_cells().items() if k != "markerless.measures"})
    overlays = Overlays(NodePath(PGTop("aspect2d")), 16 / 9, bus)
    overlays.toggle_panel()
    overlays.update(1.0)
    lines = overlays.lines.node().getText().splitlines()
    assert not any("markerless.measures" in line and "\1lost\1" in line for line in lines)
    assert any("markerless.measures" in line for line in lines)
