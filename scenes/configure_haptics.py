"""The Configure screen's haptic feedback (reference 6.5.2.7's TactorActivator and Plot2D, and 6.9.3.4): four pages,
chosen on the top row with Left/Right.

- *Settings*: feedback on or off for this patient, each mode's strength, the degrees of freedom guided per forearm,
  each mini-game's switch, the arm length the strokes are timed for (eq. 6.1). Up/Down row, Left/Right change,
  Enter save (into the profile, logged in its history), Esc back without saving.
- *Tactors*: every tactor of the rig's devices with the avatar segment it is strapped to and the direction it
  signals. Left/Right move it to another segment, N the next direction, T buzzes it (a test pulse), Enter save.
- *Speed calibration* (6.9.3.4): Enter plays a stroke along the arm at a known speed; the patient follows it with
  the arm (the wrist's speed is measured from the tracker) or says "faster" / "slower" (Left/Right set the speed
  felt); Enter keeps the trial, R plays it again, Esc drops it. From two trials on, the factor of eq. 6.2 is
  fitted (the slope of felt against true speed) and stored in the profile with its trials.
- *Live plot*: the feedback on each limb (the strongest of its tactors) over the last seconds; Enter plays a test
  pattern to watch it.
"""
from __future__ import annotations

import math
from typing import Any

from panda3d.core import Geom, GeomNode, GeomTristrips, GeomVertexData, GeomVertexFormat, GeomVertexWriter, NodePath

from game.hud import GREEN, GREY, HIGHLIGHT, WHITE, YELLOW, destroy_widgets
from haptics.layout import AXES, LayoutError, TactorLayout, TactorPlacement, bone_axis
from haptics.modes.saltation import fit_calibration_factor
from profiles.profile import HAPTICS_MODES, copy_plain
from scenes.configure_goals import BAND, PANEL_TOP, ROW_BAND, fit_to_screen, move_row

PAGES = ("Settings", "Tactors", "Speed calibration", "Live plot")
MODE_LABELS = {"augmentation": "Strength: touching objects", "guidance": "Strength: guidance to a pose",
               "saltation": "Strength: speed strokes", "cue": "Strength: cues"}
GUIDED = (("forearm_l", "Guided, left forearm"), ("forearm_r", "Guided, right forearm"))
GUIDANCE_CHOICES = ([], ["position"], ["rotation"], ["position", "rotation"])
SEGMENTS = ("upper_arm_r", "forearm_r", "hand_r", "upper_arm_l", "forearm_l", "hand_l", "upper_torso", "head",
            "lower_torso", "thigh_r", "thigh_l")
SEGMENT_LABELS = {"upper_arm_r": "Right upper arm", "forearm_r": "Right forearm", "hand_r": "Right hand",
                  "upper_arm_l": "Left upper arm", "forearm_l": "Left forearm", "hand_l": "Left hand",
                  "upper_torso": "Chest and back", "head": "Head", "lower_torso": "Waist", "thigh_r": "Right thigh",
                  "thigh_l": "Left thigh"}
AXIS_LABELS = {"+z": "up / back of the arm", "-z": "down / inside", "+x": "forward / thumb side",
               "-x": "backward / little finger side", "+y": "left", "-y": "right"}
CALIBRATION_SPEEDS_M_S = (0.3, 0.15, 0.45, 0.25, 0.6, 0.2, 0.4, 0.5)   # in this order, one per trial
FELT_STEP_M_S = 0.02
STROKE_DIRECTION = "distal"       # down the arm towards the hand, as a reach forward (Fig. 6.11)
MOVING_M_S = 0.05                 # the wrist counts as following the stroke above this speed
PLOT_S = 6.0
LIMBS = (("Right arm", ("upper_arm_r", "forearm_r", "hand_r")), ("Left arm", ("upper_arm_l", "forearm_l", "hand_l")),
         ("Trunk", ("upper_torso", "lower_torso")), ("Head", ("head",)))
ROW_TEXT = 0.07
HINTS = {"Settings": ("Up/Down setting    Left/Right change", "Enter save    Esc back without saving"),
         "Tactors": ("Up/Down tactor    Left/Right segment    N direction",
                     "T test the tactor    Enter save    Esc back"),
         "Speed calibration": ("Enter play a stroke, then Enter keep the trial    R play again",
                               "Left/Right: the patient felt it slower / faster    Esc drop the trial, back"),
         "Live plot": ("Enter play a test pattern", "Esc back")}


def placed(segment: str, axis: str, along_m: float, radius_m: float = 0.04) -> tuple[float, float, float]:
    """A tactor's position on ``segment``: ``along_m`` down its bone, on the skin facing ``axis``.

    >>> placed("forearm_l", "+z", 0.1)
    (0.0, 0.1, 0.04)
    """
    bone, side = bone_axis(segment), AXES[axis]
    return tuple(round(along_m * b + radius_m * s, 4) for b, s in zip(bone, side, strict=True))  # type: ignore[return-value]


def along_bone(placement: TactorPlacement) -> float:
    return abs(sum(p * b for p, b in zip(placement.position, bone_axis(placement.segment), strict=True)))


class HapticsPanel:
    """The four pages; ``scene`` is the `ConfigureScene`. ``update(dt_s)`` is False once the panel closed."""

    def __init__(self, scene) -> None:
        services, hud = scene.services, scene.hud
        self.services, self.hud = services, hud
        self.haptics = services.haptics
        self.profile = services.profile
        self.values: dict[str, Any] = copy_plain(self.profile.haptics)
        self.layout = TactorLayout([TactorPlacement(p.device, p.tactor, p.segment, p.position, p.axis)
                                    for p in self._current_layout().placements])
        self.page = 0
        self.row = 0
        self.saved = False
        self.trials: list[list[float]] = [list(t) for t in self.values.get("calibration_trials", [])]
        self.trial_state = "ready"      # "ready" (Enter plays) | "answer" (Left/Right felt, Enter keeps)
        self.felt_m_s = 0.0
        self.wrist: list[tuple[float, tuple[float, float, float]]] = []
        self.trial_s = 0.0
        self.plot: dict[str, list[float]] = {name: [] for name, _ in LIMBS}
        self.plot_t = 0.0

        self.root = hud.root.attachNewNode("haptics-editor")
        a = fit_to_screen(self.root, services.aspect)
        self.left, self.right = -a + 0.13, a - 0.13
        hud.panel(-a + 0.08, a - 0.08, -0.95, PANEL_TOP, parent=self.root)
        hud.text("Haptic feedback", (self.left, 0.55), fg=YELLOW, align="left", parent=self.root)
        self.devices_text = hud.text(self._devices_line(), (self.right, 0.555), fg=GREY, align="right", scale=0.066,
                                     parent=self.root)
        width = self.right - self.left
        self.tab_band = hud.panel(0, 0, *BAND, colour=ROW_BAND, parent=self.root)     # under the tabs' names
        self.tabs = []
        for i, name in enumerate(PAGES):
            x = self.left + width * (i + 0.5) / len(PAGES)
            self.tabs.append(hud.text(name, (x, 0.44), align="center", scale=0.072, parent=self.root))
        self.page_root = self.root.attachNewNode("page")
        self.hints = [hud.text("", (self.left, y), align="left", fg=GREY, scale=0.066, parent=self.root)
                      for y in (-0.8, -0.89)]
        self._build_page()

    # --- what is edited ------------------------------------------------------------------------------------------
    def _current_layout(self) -> TactorLayout:
        if self.haptics is not None:
            return self.haptics.layout
        stored = self.profile.haptics.get("layout")
        if not stored:
            return TactorLayout([])
        try:
            return TactorLayout.from_dict(stored, f"profile of {self.profile.patient}")
        except LayoutError as exc:           # a hand-edited map: say what is wrong, edit from an empty one
            self.services.notices.post(f"Haptics: the stored tactor layout is not usable ({exc})")
            return TactorLayout([])

    def _devices_line(self) -> str:
        output = getattr(self.haptics, "output", None)
        if output is None:
            return "No haptic device in this rig (add outputs: to the rig file)"
        names = ", ".join(f"{d.name} ({d.tactor_count} tactors)" for d in output.devices)
        return f"Devices: {names}"

    def _settings_rows(self) -> list[tuple[str, str]]:
        """(key, label) of every setting row."""
        rows = [("enabled", "Feedback for this patient")]
        rows += [(f"strength.{m}", MODE_LABELS[m]) for m in HAPTICS_MODES]
        rows += [(f"guidance.{segment}", label) for segment, label in GUIDED]
        rows += [(f"games.{game}", f"In {entry.cls.name}") for game, entry in self.services.minigames.items()]
        rows += [("arm_length_m", "Arm length for the strokes")]
        return rows

    def _setting_text(self, key: str) -> str:
        v = self.values
        if key == "enabled":
            return "on" if v["enabled"] else "off"
        if key.startswith("strength."):
            return f"{v['strength'][key[9:]] * 100:.0f} %"
        if key.startswith("guidance."):
            kinds = v["guidance"].get(key[9:], [])
            return " and ".join(kinds) if kinds else "off"
        if key.startswith("games."):
            return "on" if v["games"].get(key[6:], True) else "off"
        if key == "arm_length_m":
            length = v.get("arm_length_m")
            return "from the skeleton" if length is None else f"{length:.2f} m"
        return ""

    def _change_setting(self, key: str, direction: int) -> None:
        v = self.values
        if key == "enabled":
            v["enabled"] = not v["enabled"]
        elif key.startswith("strength."):
            mode = key[9:]
            v["strength"][mode] = round(min(1.0, max(0.0, v["strength"][mode] + 0.05 * direction)), 2)
        elif key.startswith("guidance."):
            segment = key[9:]
            kinds = v["guidance"].get(segment, [])
            index = next((i for i, c in enumerate(GUIDANCE_CHOICES) if c == kinds), 0)
            v["guidance"][segment] = list(GUIDANCE_CHOICES[(index + direction) % len(GUIDANCE_CHOICES)])
        elif key.startswith("games."):
            game = key[6:]
            v["games"][game] = not v["games"].get(game, True)
        elif key == "arm_length_m":
            length = v.get("arm_length_m")
            length = (0.6 if length is None else length) + 0.01 * direction
            v["arm_length_m"] = None if length < 0.295 else round(min(1.2, length), 2)

    # --- drawing -------------------------------------------------------------------------------------------------
    def _build_page(self) -> None:
        destroy_widgets(self.page_root)     # the last page's panels (removing them leaves them in DirectGUI's registry)
        for child in self.page_root.getChildren():
            child.removeNode()
        self.row_texts: list[tuple[Any, Any]] = []
        name = PAGES[self.page]
        hud = self.hud
        for hint, line in zip(self.hints, HINTS[name], strict=True):
            hint.setText(line)
        for i, tab in enumerate(self.tabs):
            tab["fg"] = HIGHLIGHT if i == self.page else WHITE
        self.band = hud.panel(self.left - 0.02, self.right + 0.02, *BAND, colour=ROW_BAND, parent=self.page_root)
        self.band.hide()
        if name in ("Settings", "Tactors"):
            count = len(self._rows())
            self.visible = min(count, 10)
            step = 0.095
            self.row_y = [0.31 - step * i for i in range(self.visible)]
            value_x = self.left + 0.62 * (self.right - self.left)
            for y in self.row_y:
                self.row_texts.append((hud.text("", (self.left + 0.04, y), align="left", scale=ROW_TEXT,
                                                parent=self.page_root),
                                       hud.text("", (value_x, y), align="left", scale=ROW_TEXT,
                                                parent=self.page_root)))
        elif name == "Speed calibration":
            self.cal_lines = [hud.text("", (self.left + 0.04, y), align="left", scale=s, fg=c,
                                       wordwrap=(self.right - self.left - 0.1) / s, parent=self.page_root)
                              for y, s, c in ((0.3, 0.075, WHITE), (0.17, 0.09, YELLOW), (0.03, 0.075, WHITE),
                                              (-0.1, 0.075, GREEN), (-0.25, 0.066, GREY), (-0.4, 0.066, GREY))]
        else:
            self._build_plot()
        self.paint()

    def _build_plot(self) -> None:
        hud = self.hud
        width = self.right - self.left
        self.plot_boxes = []
        self.plot_lines: dict[str, NodePath] = {}
        rows = len(LIMBS)
        top, bottom = 0.33, -0.68
        height = (top - bottom) / rows
        label_w = 0.5
        for i, (name, _) in enumerate(LIMBS):
            y1 = top - i * height
            y0 = y1 - height + 0.04
            hud.text(name, (self.left + 0.04, (y0 + y1) / 2 - 0.02), align="left", scale=ROW_TEXT,
                     parent=self.page_root)
            box = (self.left + label_w, self.right - 0.04, y0, y1)
            hud.panel(*box, colour=(0.0, 0.0, 0.0, 0.55), parent=self.page_root)
            self.plot_boxes.append(box)
        self.plot_width = width

    def _rows(self) -> list:
        return self._settings_rows() if PAGES[self.page] == "Settings" else self.layout.placements

    def paint(self) -> None:
        name = PAGES[self.page]
        x0 = self.left + (self.right - self.left) * self.page / len(PAGES)
        x1 = self.left + (self.right - self.left) * (self.page + 1) / len(PAGES)
        self.tab_band.setPos(0, 0, 0.44)
        self.tab_band["frameSize"] = (x0 + 0.02, x1 - 0.02, BAND[0], BAND[1])
        if self.row == 0:
            self.tab_band.show()
        else:
            self.tab_band.hide()
        if name in ("Settings", "Tactors"):
            rows = self._rows()
            first = min(max(0, self.row - 1 - self.visible // 2), max(0, len(rows) - self.visible))
            for i, (label, value) in enumerate(self.row_texts):
                index = first + i
                if index >= len(rows):
                    label.setText("")
                    value.setText("")
                    continue
                if name == "Settings":
                    key, text = rows[index]
                    label.setText(text)
                    value.setText(self._setting_text(key))
                else:
                    p = rows[index]
                    label.setText(f"{p.device} {p.tactor}: {SEGMENT_LABELS.get(p.segment, p.segment)}")
                    value.setText(f"{p.axis}  {AXIS_LABELS[p.axis]}")
                chosen = index == self.row - 1
                for text in (label, value):
                    text["fg"] = HIGHLIGHT if chosen else WHITE
                if chosen:
                    self.band.show()
                    self.band.setZ(self.row_y[i])
            if self.row == 0:
                self.band.hide()
        elif name == "Speed calibration":
            self._paint_calibration()

    def _paint_calibration(self) -> None:
        speed = self.trial_speed()
        lines = self.cal_lines
        lines[0].setText(f"Trial {len(self.trials) + 1}: a stroke down the arm at")
        lines[1].setText(f"{speed:.2f} m/s")
        if self.trial_state == "answer":
            how = "measured at the wrist" if self._measured() is not None else "set with Left/Right"
            lines[2].setText(f"Felt: {self.felt_m_s:.2f} m/s ({how})")
        else:
            lines[2].setText("Press Enter to play it; the patient follows it with the arm")
        factor = self.fitted_factor()
        lines[3].setText(f"Calibration factor {factor:.2f} from {len(self.trials)} trials (stored)" if factor
                         else f"{len(self.trials)} trials kept; two are needed for a factor")
        lines[4].setText(f"Stored factor now: {self.profile.haptics.get('calibration_factor', 1.0):.2f}")
        kept = "   ".join(f"{t:.2f} → {p:.2f}" for t, p in self.trials[-6:])
        lines[5].setText(f"Trials (true → felt, m/s): {kept}" if kept else "")

    # --- the pages' work -----------------------------------------------------------------------------------------
    def trial_speed(self) -> float:
        return CALIBRATION_SPEEDS_M_S[len(self.trials) % len(CALIBRATION_SPEEDS_M_S)]

    def fitted_factor(self) -> float | None:
        try:
            return fit_calibration_factor([(t, p) for t, p in self.trials])
        except ValueError:
            return None

    def _measured(self) -> float | None:
        """The wrist's mean speed while it moved during the trial (m/s), or None (no tracker, no movement)."""
        moving_m, moving_s = 0.0, 0.0
        for (t0, p0), (t1, p1) in zip(self.wrist, self.wrist[1:], strict=False):
            dt = t1 - t0
            if dt <= 0:
                continue
            d = math.dist(p0, p1)
            if d / dt > MOVING_M_S:
                moving_m += d
                moving_s += dt
        return moving_m / moving_s if moving_s >= 0.2 else None

    def play_stroke(self) -> None:
        speed = self.trial_speed()
        self.wrist = []
        self.trial_s = 0.0
        played = self.haptics.stroke(STROKE_DIRECTION, speed) if self.haptics is not None else False
        if not played:
            self.services.notices.post("No haptic device to play the stroke on (or F9 has stopped the motors)")
        self.felt_m_s = speed
        self.trial_state = "answer"

    def keep_trial(self) -> None:
        services = self.services
        truth = self.trial_speed()
        self.trials.append([truth, round(self.felt_m_s, 3)])
        factor = self.fitted_factor()
        old = self.profile.haptics.get("calibration_factor", 1.0)
        self.profile.haptics["calibration_trials"] = [list(t) for t in self.trials]
        self.values["calibration_trials"] = [list(t) for t in self.trials]
        if factor is not None:
            self.profile.haptics["calibration_factor"] = round(factor, 3)
            self.values["calibration_factor"] = round(factor, 3)
            self.profile.log("haptics.calibration_factor", old, round(factor, 3),
                             f"fitted from {len(self.trials)} comparison strokes (6.9.3.4)")
        services.save_profile()
        services.session.event("haptics_calibration", true_m_s=truth, felt_m_s=round(self.felt_m_s, 3),
                               factor=None if factor is None else round(factor, 3))
        self.trial_state = "ready"

    def save(self) -> None:
        services, profile = self.services, self.profile
        old = copy_plain(profile.haptics)
        self.values["layout"] = self.layout.to_dict()
        profile.haptics = copy_plain(self.values)
        profile.log("haptics", {k: old[k] for k in old if k != "layout"},
                    {k: self.values[k] for k in self.values if k != "layout"}, "set on the configuration screen")
        if old.get("layout") != self.values["layout"]:
            profile.log("haptics.layout", old.get("layout"), self.values["layout"], "tactors mapped on the screen")
        if self.haptics is not None:
            self.haptics.set_layout(self.layout)
        services.save_profile()
        services.session.event("configuration", game="haptics", new={k: v for k, v in self.values.items()
                                                                      if k != "layout"})
        services.notices.post("Saved the haptic feedback settings")
        self.saved = True

    def _tactor_keys(self, placement: TactorPlacement, direction: int) -> None:
        index = SEGMENTS.index(placement.segment) if placement.segment in SEGMENTS else -1
        segment = SEGMENTS[(index + direction) % len(SEGMENTS)]
        along = along_bone(placement)
        placement.segment = segment
        placement.position = placed(segment, placement.axis, along)

    def _next_axis(self, placement: TactorPlacement) -> None:
        axes = list(AXES)
        placement.axis = axes[(axes.index(placement.axis) + 1) % len(axes)]
        placement.position = placed(placement.segment, placement.axis, along_bone(placement))

    def _sample(self, dt_s: float) -> None:
        """The live plot's and the calibration's readings, every frame."""
        self.plot_t += dt_s
        self.trial_s += dt_s
        state = self.haptics.state() if self.haptics is not None else {}
        for name, segments in LIMBS:
            level = 0.0
            for p in self.layout.placements:
                if p.segment in segments:
                    values = state.get(p.device) or ()
                    if p.tactor < len(values):
                        level = max(level, float(values[p.tactor]))
            series = self.plot[name]
            series.append(level)
            del series[:-int(PLOT_S * 30)]
        if self.trial_state == "answer" and self.trial_s < 5.0:
            wrist = self.services.bus.value("hand.right.pos_m")
            if isinstance(wrist, (tuple, list)) and len(wrist) == 3:
                self.wrist.append((self.trial_s, tuple(float(v) for v in wrist)))

    def _draw_plot(self) -> None:
        for name, line in list(self.plot_lines.items()):
            line.removeNode()
            del self.plot_lines[name]
        for (name, _), (x0, x1, y0, y1) in zip(LIMBS, self.plot_boxes, strict=True):
            series = self.plot[name]
            if len(series) < 2:
                continue
            count = int(PLOT_S * 30)
            points = [(x1 - (len(series) - 1 - i) * (x1 - x0) / count, y0 + 0.01 + level * (y1 - y0 - 0.02))
                      for i, level in enumerate(series)]
            self.plot_lines[name] = self.page_root.attachNewNode(_area(f"plot-{name}", points, y0 + 0.01))

    # --- the frame -----------------------------------------------------------------------------------------------
    def update(self, dt_s: float) -> bool:
        """Run one frame; False once Esc (or Enter on the settings or tactors) has closed the panel."""
        controls = self.services.controls
        self._sample(dt_s)
        name = PAGES[self.page]
        rows = self._rows() if name in ("Settings", "Tactors") else []
        if rows:
            self.row = move_row(controls, self.row, len(rows) + 1)
        elif controls.consume("up") or controls.consume("down"):
            self.row = 0
        for action, direction in (("left", -1), ("right", 1)):
            if not controls.consume(action):
                continue
            if self.row == 0 and not (name == "Speed calibration" and self.trial_state == "answer"):
                self.page = (self.page + direction) % len(PAGES)
                self.row = 0
                self._build_page()
                return True
            if name == "Settings":
                self._change_setting(rows[self.row - 1][0], direction)
            elif name == "Tactors":
                self._tactor_keys(rows[self.row - 1], direction)
            elif name == "Speed calibration":
                self.felt_m_s = max(0.02, round(self.felt_m_s + FELT_STEP_M_S * direction, 3))
            self.services.audio.play("move")
        if name == "Tactors" and self.row > 0:
            placement = rows[self.row - 1]
            if controls.consume("next_axis"):
                self._next_axis(placement)
            if controls.consume("test_tactor") and self.haptics is not None:
                self.haptics.test_tactor(placement.device, placement.tactor)
        if name == "Speed calibration" and self.trial_state == "answer":
            measured = self._measured()
            if measured is not None and self.trial_s < 5.0:
                self.felt_m_s = round(measured, 3)
            if controls.consume("repeat"):
                self.play_stroke()
        if controls.consume("select"):
            if name in ("Settings", "Tactors"):
                self.save()
                destroy_widgets(self.root)     # its panels: removing the node leaves them in DirectGUI's registry
                self.root.removeNode()
                return False
            if name == "Speed calibration":
                self.keep_trial() if self.trial_state == "answer" else self.play_stroke()
            elif self.haptics is not None:
                self.haptics.stroke(STROKE_DIRECTION, 0.3)
                if self.haptics.output is not None:
                    self.haptics.cue("success")
        if controls.consume("back"):
            if name == "Speed calibration" and self.trial_state == "answer":
                self.trial_state = "ready"          # the trial is dropped; Esc again leaves
                self.paint()
                return True
            destroy_widgets(self.root)     # its panels: removing the node leaves them in DirectGUI's registry
            self.root.removeNode()
            return False
        self.paint()
        if name == "Live plot":
            self._draw_plot()
        return True


def _area(name: str, points: list[tuple[float, float]], floor: float, colour=YELLOW) -> GeomNode:
    """The area under a curve as filled triangles (a line's width is not kept by every renderer; a fill is)."""
    data = GeomVertexData(name, GeomVertexFormat.getV3c4(), Geom.UHStream)
    vertex, col = GeomVertexWriter(data, "vertex"), GeomVertexWriter(data, "color")
    strip = GeomTristrips(Geom.UHStream)
    for k, (x, y) in enumerate(points):
        for z in (floor, max(y, floor + 0.006)):        # a hairline at rest, so the axis shows
            vertex.addData3(x, 0, z)
            col.addData4(*colour)
        strip.addVertices(2 * k, 2 * k + 1)
    strip.closePrimitive()
    geom = Geom(data)
    geom.addPrimitive(strip)
    node = GeomNode(name)
    node.addGeom(geom)
    return node
