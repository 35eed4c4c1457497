"""The end of a mini-game: what was achieved, what was collected; play again, island or ship."""
from __future__ import annotations

from assets import shapes
from game.hud import GREEN, GREY, WHITE, YELLOW
from scenes.base import Scene


def measure_label(key: str) -> str:
    """'mean_speed_kmh' -> 'mean speed (km/h)': the unit in a name becomes the unit on screen."""
    units = {"kmh": "km/h", "m": "m", "s": "s", "deg": "deg", "dps": "deg/s", "uv": "uV", "pct": "%"}
    words = key.split("_")
    if len(words) > 1 and words[-1] in units:
        return " ".join(words[:-1]) + f" ({units[words[-1]]})"
    return " ".join(words)


class ResultsScene(Scene):
    name = "results"
    background = (0.1, 0.16, 0.28, 1)

    def setup(self, game: str, result, award, previous=None, **_):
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
            gem.setPos(side * 4.3, 8, 2.6 - (i // 2) * 1.3)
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
        hud.panel(-1.25, 1.25, -0.95, 0.66)
        hud.text(headline, (0, 0.52), scale=0.11, fg=colour)
        y = 0.38
        for line in result.summary[:5]:
            hud.text(line, (0, y), wordwrap=30)
            y -= 0.09 * (1 + len(line) // 60)
        y -= 0.03
        artifacts = services.rules.artifacts
        found = ", ".join(f"{n} {artifacts[k].label}" for k, n in award.artifacts.items()) or "no artifacts"
        hud.text(f"Collected: {found}", (0, y), fg=YELLOW, wordwrap=30)
        y -= 0.1
        if award.effort_topped_up:
            hud.text("Your effort earned extra shells", (0, y), fg=GREY)
            y -= 0.09
        if award.bonus_points:
            hud.text(f"Set bonus +{award.bonus_points:g} points", (0, y), fg=GREEN)
            y -= 0.09
        if award.new_tablets:
            numbers = ", ".join(str(n) for n in award.new_tablets)
            plural = "s" if len(award.new_tablets) > 1 else ""
            hud.text(f"Story tablet{plural} {numbers} unlocked: see the inventory", (0, y), fg=GREEN)
            y -= 0.09
        self._measures_table(result.measures, previous or {}, y - 0.02)
        self.menu = hud.menu([("retry", "Play again"), ("island", "Back to the island"), ("ship", "Sail to the ship")],
                             pos=(0, -0.56), width=1.1, scale=0.066)

    def _measures_table(self, measures: dict, previous: dict, top: float) -> None:
        """This time against last time, for the numbers the game reports (knowledge of results)."""
        rows = [(k, v) for k, v in measures.items() if isinstance(v, (int, float))][:3]
        if not rows:
            return
        hud = self.hud
        hud.text("this time", (0.55, top), fg=GREY, scale=0.066)
        hud.text("last time", (0.95, top), fg=GREY, scale=0.066)
        for i, (key, value) in enumerate(rows):
            y = top - 0.07 * (i + 1)
            hud.text(measure_label(key), (-1.15, y), align="left", scale=0.066)
            hud.text(f"{value:g}", (0.55, y), scale=0.066, fg=YELLOW)
            last = previous.get(key)
            hud.text("-" if last is None else f"{last:g}", (0.95, y), scale=0.066)

    def update(self, dt_s):
        super().update(dt_s)
        for gem in self.gems:
            gem.setH(self.elapsed_s * 90)
        choice = self.menu.update(self.services.controls)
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
