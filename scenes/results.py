"""The end of a mini-game: what was achieved, what was collected, this time against last time, and any new
baseline the game set; then play again, the island or the ship.

A new baseline is shown here, in the measures table, not left to a notice: notices do not follow the player
from the game into this screen.
"""
from __future__ import annotations

from collections.abc import Mapping

from assets import shapes
from game.hud import BODY_TEXT, GREEN, GREY, WHITE, YELLOW
from game.units import measure_label, number
from scenes.base import Scene

PANEL_HALF_WIDTH = 1.4      # the panel; the gems turn beside it (x = +-GEM_X_M at 8 m: +-1.59 on a 16:9 screen)
GEM_X_M = 5.0
PANEL_TOP, CONTENT_BOTTOM = 0.66, -0.72   # the text stays between these; the menu row sits under them
TABLE_ROWS = 4
ROW = 0.085                 # line spacing of body text
TABLE_ROW = 0.075


def baselines_set_by(history: list[dict], game_name: str, baseline_measures: Mapping[str, str],
                  measures: Mapping[str, object]) -> dict[str, float | None]:
    """The measures of this game that just became a baseline, each with the baseline it replaced (None: the first).

    Read from the profile's history: the last change of the measure's parameter set it to exactly this value, on
    account of this game (``why`` starts with the game's name).

    >>> history = [{"what": "baseline.cervical_rotation_deg", "old": 47.0, "new": 59.0,
    ...             "why": "Three Wind Gods: mean_rotation_arc_deg 59"}]
    >>> baselines_set_by(history, "Three Wind Gods", {"mean_rotation_arc_deg": "cervical_rotation_deg",
    ...               "mean_flexion_arc_deg": "cervical_flexion_deg"}, {"mean_rotation_arc_deg": 59.0,
    ...               "mean_flexion_arc_deg": 40.0})
    {'mean_rotation_arc_deg': 47.0}
    """
    found: dict[str, float | None] = {}
    for measure, parameter in baseline_measures.items():
        value = measures.get(measure)
        if not isinstance(value, (int, float)):
            continue
        last = next((c for c in reversed(history) if c.get("what") == f"baseline.{parameter}"), None)
        if last is not None and last.get("new") == round(float(value), 3) \
                and str(last.get("why", "")).startswith(f"{game_name}:"):
            found[measure] = last.get("old")
    return found


def table_rows(measures: Mapping[str, object], baseline_measures: Mapping[str, str],
               limit: int = TABLE_ROWS) -> list[tuple[str, float]]:
    """The numbers to show: the ones baselines come from first (they are what the therapist set goals for)."""
    numeric = [(k, v) for k, v in measures.items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    numeric.sort(key=lambda kv: kv[0] not in baseline_measures)
    return numeric[:limit]


class ResultsScene(Scene):
    name = "results"
    body_menus = True
    background = (0.1, 0.16, 0.28, 1)

    def setup(self, game: str, result, award, previous=None, new_baselines=None, **_):
        services, hud = self.services, self.hud
        self.game_id, self.result, self.award = game, result, award
        self.label = "results"
        cls = services.minigames[game].cls
        self.add_lights()
        self.gems = []
        for i, kind in enumerate(award.artifacts):
            gem = shapes.octahedron(0.4, services.rules.artifacts[kind].colour)
            gem.reparentTo(self.world)
            side = -1 if i % 2 == 0 else 1
            gem.setPos(side * GEM_X_M, 8, 2.6 - (i // 2) * 1.3)
            self.gems.append(gem)
        services.camera.setPos(0, 0, 1.6)
        services.camera.lookAt(0, 8, 1.6)
        if result.aborted:
            headline, colour = "Game ended", WHITE
        elif result.success:
            headline, colour = "Well done!", GREEN
        else:
            headline, colour = "Good effort: you keep all you found", YELLOW
        hud.title(cls.name)
        half = min(PANEL_HALF_WIDTH, services.aspect - 0.06)
        hud.panel(-half, half, -0.97, PANEL_TOP)
        hud.text(headline, (0, 0.55), scale=0.11, fg=colour)
        baselines = getattr(cls, "baseline_measures", {}) or {}
        measures = dict(result.measures or {})
        if new_baselines is None:      # the mini-game host may say which ({measure: old}); else the history does
            new_baselines = {} if result.aborted else baselines_set_by(
                services.profile.history, cls.name, baselines, measures)
        self.new_baselines = dict(new_baselines)
        rows = table_rows(measures, baselines)
        table_height = (len(rows) + 1) * TABLE_ROW + 0.04 if rows else 0.0
        y = self._story(result, award, wrap=2 * (half - 0.1) / BODY_TEXT, top=0.42,
                        bottom=CONTENT_BOTTOM + table_height)
        if rows:
            self._measures_table(rows, previous or {}, y - 0.03, half)
        self.menu = hud.menu([("retry", "Play again"), ("island", "Back to the island"), ("ship", "Sail to the ship")],
                             pos=(0, -0.85), width=0.82, scale=0.07, horizontal=True)

    def _story(self, result, award, wrap: float, top: float, bottom: float) -> float:
        """The game's own summary, what was collected and unlocked, from ``top`` down; lines that would reach
        ``bottom`` are left out (the game's summary first: what was collected is always shown). Returns the y
        under the last line."""
        hud, artifacts = self.hud, self.services.rules.artifacts
        found = ", ".join(f"{n} {artifacts[k].label}" for k, n in award.artifacts.items()) or "no artifacts"
        after = [(f"Collected: {found}", YELLOW)]
        if award.effort_topped_up:
            after.append(("Your effort earned extra shells", GREY))
        if award.bonus_points:
            after.append((f"Set bonus +{award.bonus_points:g} points", GREEN))
        if award.new_tablets:
            numbers = ", ".join(str(n) for n in award.new_tablets)
            plural = "s" if len(award.new_tablets) > 1 else ""
            after.append((f"Story tablet{plural} {numbers} unlocked: see the inventory", GREEN))
        y = top
        lines = [(line, WHITE) for line in result.summary] + [(None, None)] + after
        after_rows = sum(self._rows(text, wrap) for text, _ in after)
        for text, colour in lines:
            if text is None:
                y -= 0.03          # a little air between the game's words and the rewards
                continue
            rows = self._rows(text, wrap)
            if colour == WHITE and y - ROW * (rows + after_rows) < bottom:
                continue           # no room left for this summary line before the rewards
            hud.text(text, (0, y), wordwrap=wrap, fg=colour)
            y -= ROW * rows
        return y

    def _rows(self, text: str, wrap: float) -> int:
        probe = self.hud.text(text, (0, 0), wordwrap=wrap)
        rows = probe.textNode.getNumRows()
        probe.destroy()
        return rows

    def _measures_table(self, rows: list[tuple[str, float]], previous: dict, top: float, half: float) -> None:
        """This time against last time (knowledge of results), each new baseline marked."""
        hud, small = self.hud, 0.066
        this_x, last_x, mark_x = 0.3, 0.72, half - 0.06
        hud.text("this time", (this_x, top), fg=GREY, scale=small)
        hud.text("last time", (last_x, top), fg=GREY, scale=small)
        for i, (key, value) in enumerate(rows):
            y = top - TABLE_ROW * (i + 1)
            hud.text(measure_label(key), (-half + 0.1, y), align="left", scale=small)
            hud.text(number(value), (this_x, y), scale=small, fg=YELLOW)
            last = previous.get(key)
            hud.text("-" if not isinstance(last, (int, float)) else number(last), (last_x, y), scale=small)
            if key in self.new_baselines:
                hud.text("new baseline", (mark_x, y), align="right", scale=small, fg=GREEN)

    def update(self, dt_s):
        super().update(dt_s)
        for gem in self.gems:
            gem.setH(self.elapsed_s * 90)
        choice = self.menu.update(self.services.controls, self.pointer, dt_s)
        self.chose(self.menu, choice)
        if choice:
            self.services.audio.play("select")
        if choice == "retry":
            self.services.flow.go("MiniGame", game=self.game_id)
        elif choice == "island":
            self.services.flow.go("Island", travel_to=self.game_id)
        elif choice == "ship" or self.services.controls.consume("back"):
            self.services.flow.go("Ship", award=self.award)

    def teardown(self):
        self.menu.destroy()
