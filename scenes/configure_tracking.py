"""Configure > Tracking and measures: the honest table of which movements the running rig can measure now.

One row per measure the games and the study use (`game.markerless_measures.MEASURES`): what it is, which mini-games
read it, and whether this rig delivers it. A markerless rig's root says, measure by measure, why it cannot (its
``markerless.measures``: no ankles seen, no ear, eye or nose for the neck's rotation ...); a marker rig measures
them all. A measure the rig delivers but whose signal is not on the bus right now (a sensor unplugged, a rig with
no tracker) says that too. The table follows the rig live (a patient turning away from a webcam loses the neck's
rotation); Enter or Esc closes it. A mini-game whose measure is missing shows the same reason on its screen
instead of numbers (`scenes.minigame_scene`).
"""
from __future__ import annotations

from game.hud import AMBER, GREEN, GREY, WHITE, YELLOW, destroy_widgets
from game.markerless_measures import LABELS, SIGNALS, is_markerless, measure_of, rig_measures
from scenes.configure_goals import PANEL_TOP, fit_to_screen

ROW_TEXT = 0.068
ROW_STEP = 0.165            # room for a reason wrapped on two lines
FIRST_ROW_Y = 0.18
HINT = "Enter or Esc back"
MARKER_RIG = "A marker tracker: it measures every movement the games use."
NOT_AVAILABLE = (1.0, 0.45, 0.4, 1)     # the HUD's red, lightened: readable small on the dark panel
MEASURE_WORDS = {"gait.speed_kmh": "Walking speed", "reach": "Reach height", "head.flexion": "Neck flexion",
                 "head.lateral": "Neck lateral flexion", "head.rotation": "Neck rotation", "trunk": "Trunk lean"}


def games_using(minigames, measure: str) -> list[str]:
    """The names of the installed mini-games that read ``measure``."""
    return [entry.cls.name for entry in minigames.values()
            if any(measure_of(signal) == measure for signal in getattr(entry.cls, "signals", ()))]


def table_rows(bus, minigames) -> list[tuple[str, str, str, tuple]]:
    """(measure key, label with its games, status text, status colour) per row, from the bus now.

    >>> from input_plugins.bus import SignalBus
    >>> bus = SignalBus(clock=lambda: 0.0)
    >>> bus.publish("markerless.measures", {"head.rotation": "no ear, eye or nose seen"})
    >>> [row[2] for row in table_rows(bus, {}) if row[0] == "head.rotation"]
    ['Not available: no ear, eye or nose seen']
    """
    table = rig_measures(bus.value)
    rows = []
    for measure, reason in table.items():
        games = games_using(minigames, measure)
        label = MEASURE_WORDS.get(measure, LABELS.get(measure, measure))
        if reason:
            status, colour = f"Not available: {reason}", NOT_AVAILABLE
        elif SIGNALS.get(measure) and not any(bus.fresh(s) for s in SIGNALS[measure]):
            status, colour = "Measured by this rig, but no signal now", AMBER
        elif not SIGNALS.get(measure):
            status, colour = "Available (no game reads it yet)", GREEN
        else:
            status, colour = "Available", GREEN
        rows.append((measure, label + (f"\n{', '.join(games)}" if games else ""), status, colour))
    return rows


def rig_line(bus) -> str:
    """What kind of rig is running, in one line."""
    if not is_markerless(bus.value):
        return MARKER_RIG
    cells = bus.value("markerless.cells")
    names = sorted(cells) if isinstance(cells, dict) else []
    people = bus.value("markerless.people")
    seen = f", {people} {'person' if people == 1 else 'people'} seen" if isinstance(people, int) else ""
    return (f"A markerless rig: {len(names)} {'cell' if len(names) == 1 else 'cells'}{seen}. "
            "What it can measure now (Tab shows what each cell sees):")


class TrackingPanel:
    def __init__(self, scene) -> None:
        services, hud = scene.services, scene.hud
        self.services = services
        self.root = hud.root.attachNewNode("tracking")
        a = fit_to_screen(self.root, services.aspect)
        left, right = -a + 0.13, a - 0.13
        hud.panel(-a + 0.08, a - 0.08, -0.95, PANEL_TOP, parent=self.root)
        hud.text("Tracking and measures", (left, 0.55), fg=YELLOW, align="left", parent=self.root)
        self.rig = hud.text("", (left, 0.44), fg=WHITE, align="left", scale=0.07, parent=self.root)
        status_x = left + 1.35
        hud.text("Measure, and the games that use it", (left + 0.04, 0.31), fg=GREY, align="left", scale=ROW_TEXT,
                 parent=self.root)
        hud.text("This rig", (status_x, 0.31), fg=GREY, align="left", scale=ROW_TEXT, parent=self.root)
        wrap = (right - status_x) / ROW_TEXT
        self.keys = list(rig_measures(lambda name: None))
        self.cells = []
        for i, _ in enumerate(self.keys):
            y = FIRST_ROW_Y - ROW_STEP * i
            self.cells.append((hud.text("", (left + 0.04, y), align="left", scale=ROW_TEXT, parent=self.root,
                                        wordwrap=(status_x - left - 0.1) / ROW_TEXT),
                               hud.text("", (status_x, y), align="left", scale=ROW_TEXT, parent=self.root,
                                        wordwrap=wrap)))
        hud.text(HINT, (left, -0.89), align="left", fg=GREY, scale=ROW_TEXT, parent=self.root)
        self.rows: list[tuple[str, str, str, tuple]] = []
        self.paint()

    def paint(self) -> None:
        services = self.services
        self.rig.setText(rig_line(services.bus))
        self.rows = table_rows(services.bus, services.minigames)[:len(self.cells)]
        for (label_text, status_text), (_, label, status, colour) in zip(self.cells, self.rows, strict=False):
            label_text.setText(label)
            status_text.setText(status)
            status_text["fg"] = colour

    def update(self) -> bool:
        """Run one frame (the table follows the rig); False once Enter or Esc has closed it."""
        controls = self.services.controls
        self.paint()
        if controls.consume("select") or controls.consume("back"):
            destroy_widgets(self.root)     # its panels: removing the node leaves them in DirectGUI's registry
            self.root.removeNode()
            return False
        return True
