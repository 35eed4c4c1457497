"""Overlays any scene can show: the key help (F1) and the live signal panel (Tab).

The signal panel is the single-display form of the therapist's panel: every bus signal with its value,
unit and age, red when older than the sensor-lost limit. While a markerless rig publishes on the bus, the panel
also shows its cells' and fused stick figures beside the signals (`game.markerless_view`; over the whole width
on a screen too narrow for both).
"""
from __future__ import annotations

from direct.gui.DirectGui import DirectFrame
from direct.gui.OnscreenText import OnscreenText
from panda3d.core import TextNode

from game.hud import CONTENT_TOP
from game.units import on_screen
from input_plugins.bus import SENSOR_LOST_AFTER_S

HELP_TEXT = """Menus: arrows or W/S choose, Enter select, Esc back
Island: W/S walk, A/D turn, drag the mouse to look, M map
Mini-game: Esc end, P pause, F9 every haptic motor off
F1 this help, Tab live signals
Simulated patient: Q/E raise left/right arm, [ ] walking speed
I/K head extension/flexion, J/L rotation, U/O lateral flexion
Z/X/C/V say left/right/go/stop, F8 unplug the sensors"""
PANEL_REFRESH_S = 0.2
SIGNALS_RIGHT = 1.8             # the signal list's right edge, from the screen's left edge (aspect2d units)
#: signals published about once a second, red only when older than this (the markerless root's measures are sent
#: when they change and once a second)
SLOW_LOST_AFTER_S = {"markerless.measures": 3.0}
VIEW_MIN_WIDTH = 1.3            # the markerless view beside the list needs this much room, else it covers the list


def _format(value) -> str:
    if isinstance(value, float):
        return f"{value:.2f}"
    if isinstance(value, (tuple, list)) and all(isinstance(v, (int, float)) for v in value):
        return "(" + ", ".join(f"{v:.2f}" for v in value) + ")"
    if isinstance(value, dict):
        return f"{len(value)} entries"              # a pose's segments, a webcam frame's image and matrices
    if isinstance(value, (tuple, list)) and value and all(isinstance(row, (tuple, list)) for row in value):
        return f"{len(value)}×{len(value[0])} matrix"   # aruco.camera_from_table: one line, not sixteen numbers
    text = str(value)
    return text if len(text) <= 40 else text[:37] + "..."


class Overlays:
    def __init__(self, parent, aspect: float, bus) -> None:
        self.bus = bus
        self.aspect = aspect
        self.markerless = None          # the markerless rig's figures (game.markerless_view), made when one publishes
        self.root = parent.attachNewNode("overlays")
        self.root.setBin("gui-popup", 60)
        self.help = self.root.attachNewNode("help")
        DirectFrame(parent=self.help, frameColor=(0, 0, 0, 0.88), frameSize=(-aspect + 0.1, aspect - 0.1, -0.55, 0.55))
        OnscreenText(parent=self.help, text=HELP_TEXT, scale=0.07, fg=(1, 1, 1, 1), pos=(-aspect + 0.2, 0.38),
                     align=TextNode.ALeft)
        self.help.hide()
        self.panel = self.root.attachNewNode("signals")
        self.panel_frame = DirectFrame(parent=self.panel, frameColor=(0, 0, 0, 0.85),
                                       frameSize=(-0.05, 1.75, -1.6, 0.08), pos=(-aspect + 0.05, 0, 0.72))
        self.lines = OnscreenText(parent=self.panel, text="", scale=0.066, fg=(1, 1, 1, 1), align=TextNode.ALeft,
                                  pos=(-aspect + 0.08, 0.72), mayChange=True)
        self.panel.hide()
        self._since_refresh_s = PANEL_REFRESH_S

    def toggle_help(self) -> None:
        self.help.show() if self.help.isHidden() else self.help.hide()

    def toggle_panel(self) -> None:
        self.panel.show() if self.panel.isHidden() else self.panel.hide()
        if self.panel.isHidden() and self.markerless is not None:
            self.markerless.hide()
        self._since_refresh_s = PANEL_REFRESH_S

    def _paint_markerless(self) -> None:
        """The markerless rig's figures while its root publishes; nothing (and nothing made) on a marker rig."""
        from game.markerless_measures import MARKERLESS_SIGNALS
        values = {name: self.bus.value(name) for name in (*MARKERLESS_SIGNALS, "markerless.people")}
        if not any(values[name] is not None for name in MARKERLESS_SIGNALS):
            if self.markerless is not None:
                self.markerless.hide()
                self.lines.show()
                self.panel_frame.show()
            return
        if self.markerless is None:
            from game.markerless_view import MarkerlessView
            left = -self.aspect + SIGNALS_RIGHT + 0.02
            if self.aspect - 0.04 - left < VIEW_MIN_WIDTH:
                left = -self.aspect + 0.05          # too narrow for both: the figures take the whole width
            self.markerless = MarkerlessView(self.panel, left, self.aspect - 0.04, -0.92, CONTENT_TOP)
        covers_list = self.markerless.left < -self.aspect + SIGNALS_RIGHT
        for node in (self.lines, self.panel_frame):
            node.hide() if covers_list else node.show()
        self.markerless.show()
        self.markerless.paint(values)

    def update(self, dt_s: float) -> None:
        if self.panel.isHidden():
            return
        self._since_refresh_s += dt_s
        if self._since_refresh_s < PANEL_REFRESH_S:
            return
        self._since_refresh_s = 0.0
        rows = []
        for name, signal in sorted(self.bus.snapshot().items()):
            age = self.bus.age_s(name)
            colour = "\1lost\1" if age > SLOW_LOST_AFTER_S.get(name, SENSOR_LOST_AFTER_S) else ""
            end = chr(2) if colour else ""
            rows.append(f"{colour}{name}: {_format(signal.value)} {on_screen(signal.unit)}  ({age:.1f} s){end}")
        self.lines.setText("Live signals\n" + "\n".join(rows[:22]))
        self._paint_markerless()


def register_text_properties() -> None:
    """A red text style for lost signals (used as \\1lost\\1 ... \\2 inside panel text)."""
    from panda3d.core import TextProperties, TextPropertiesManager
    lost = TextProperties()
    lost.setTextColor(1, 0.35, 0.3, 1)
    TextPropertiesManager.getGlobalPtr().setProperties("lost", lost)
