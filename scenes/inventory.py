"""The inventory on the ship: artifacts by type and value, and the nine story tablets.

Arrows move between tablets, Enter reads an unlocked one, Esc returns to the ship.
"""
from __future__ import annotations

from direct.gui.DirectGui import DirectFrame

from assets import shapes
from game.hud import BODY_TEXT, GREEN, GREY, HIGHLIGHT, WHITE, YELLOW
from game.story import load_tablets
from scenes.base import Scene

UNLOCKED = (0.42, 0.3, 0.16, 0.95)
LOCKED = (0.2, 0.2, 0.22, 0.95)
OPEN_TEXT = (0.7, 1.0, 0.7, 1)
LEFT_WIDTH = 1.15            # the artifacts' panel
TILE, GAP = 0.27, 0.04       # the tablets' grid, between the two panels
GRID_TOP = 0.47
SMALL = 0.066
# The camera looks at (0.3, 4, 2.6) from (0.3, -6, 3.4) with a 70 degree horizontal field: at the table, 10 m away,
# one aspect2d unit is ~3.94 m. The gems stand on the table under the tablets' grid, between the panels.
METRES_PER_UNIT = 3.94
GEM_SPACING = 0.22           # aspect2d units between two gems
GEM_Y = -0.5                 # their height on screen


class InventoryScene(Scene):
    name = "inventory"
    background = (0.16, 0.1, 0.06, 1)

    def setup(self, **_):
        services, hud = self.services, self.hud
        rules, inventory = services.rules, services.inventory
        self.tablets = load_tablets()
        left = -services.aspect + 0.06
        grid_left = left + LEFT_WIDTH + 0.07
        grid_centre = grid_left + 1.5 * TILE + GAP
        reader_left = grid_left + 3 * TILE + 2 * GAP + 0.07
        reader_right = services.aspect - 0.06
        self.add_lights()
        services.camera.setPos(0.3, -6, 3.4)
        services.camera.lookAt(0.3, 4, 2.6)      # the table sits low on the screen, under the tablets
        table = shapes.box(7, 3, 0.3, (0.4, 0.24, 0.12))
        table.reparentTo(self.world)
        table.setPos(0, 4, 0)
        self.gems = []
        count = len(rules.artifacts)
        for i, (key, kind) in enumerate(rules.artifacts.items()):
            gem = shapes.octahedron(0.16 + 0.03 * kind.value ** 0.5, kind.colour)
            gem.reparentTo(self.world)
            x = grid_centre + (i - (count - 1) / 2) * GEM_SPACING
            gem.setPos(0.3 + x * METRES_PER_UNIT, 4, 2.6 + GEM_Y * METRES_PER_UNIT)
            if not inventory.counts.get(key):
                gem.setColorScale(0.3, 0.3, 0.3, 1)
            self.gems.append(gem)

        hud.title("Inventory and the story of Magupta")
        hud.panel(left, left + LEFT_WIDTH, -0.95, 0.66)
        hud.text("Artifacts", (left + LEFT_WIDTH / 2, 0.55), fg=YELLOW, scale=0.09)
        y = 0.42
        for key, kind in rules.artifacts.items():
            count = inventory.counts.get(key, 0)
            DirectFrame(parent=hud.root, frameColor=(*kind.colour, 1), frameSize=(-0.035, 0.035, -0.035, 0.035),
                        pos=(left + 0.09, 0, y + 0.02))
            hud.text(f"{kind.label}", (left + 0.16, y), align="left")
            hud.text(f"{count} × {kind.value} pts  (set in {rules.set_size - count % rules.set_size})",
                     (left + 0.16, y - 0.08), align="left", fg=GREY, scale=BODY_TEXT * 0.9)
            y -= 0.2
        hud.text(f"Set bonuses: {inventory.bonus_points:g} pts", (left + 0.06, y), align="left", fg=GREEN)
        hud.text(f"Total: {inventory.points(rules):g} points", (left + 0.06, y - 0.1), align="left", fg=YELLOW)

        self.tiles, self.tile_texts = [], []
        for i, tablet in enumerate(self.tablets):
            col, row = i % 3, i // 3
            tile = DirectFrame(parent=hud.root, frameColor=LOCKED, frameSize=(-TILE / 2, TILE / 2, -TILE / 2, TILE / 2),
                               pos=(grid_left + TILE / 2 + col * (TILE + GAP), 0, GRID_TOP - row * (TILE + GAP)))
            number = hud.text(str(tablet.number), (0, 0.01), scale=0.1, parent=tile)
            state = hud.text("", (0, -0.1), scale=SMALL, parent=tile)
            self.tiles.append(tile)
            self.tile_texts.append((number, state))
        self.selected = 0
        hud.panel(reader_left, reader_right, -0.95, 0.66)
        self.reader = (reader_left + 0.05, reader_right - 0.05)
        self.reader_title = hud.text("", ((reader_left + reader_right) / 2, 0.55), fg=YELLOW, scale=BODY_TEXT,
                                     wordwrap=(reader_right - reader_left - 0.1) / BODY_TEXT)
        self.reader_text = hud.text("", (reader_left + 0.05, 0.33), align="left",
                                    wordwrap=(reader_right - reader_left - 0.1) / 0.07, scale=0.07)
        hud.text("Arrows: choose a tablet\nEnter: read    Esc: ship", (grid_centre, -0.78), fg=GREY, scale=SMALL)
        self._paint()

    def _paint(self) -> None:
        rules, inventory = self.services.rules, self.services.inventory
        for i, tile in enumerate(self.tiles):
            selected, unlocked = i == self.selected, self.tablets[i].number in inventory.tablets
            tile.setScale(1.08 if selected else 1.0)
            tile["frameColor"] = HIGHLIGHT if selected else (UNLOCKED if unlocked else LOCKED)
            number, state = self.tile_texts[i]
            dark = (0, 0, 0, 1)
            number.setFg(dark if selected else (WHITE if unlocked else GREY))
            state.setFg(dark if selected else (OPEN_TEXT if unlocked else GREY))
            state.setText("open" if unlocked else "locked")
        tablet = self.tablets[self.selected]
        if tablet.number in inventory.tablets:
            self.reader_title.setText(f"Tablet {tablet.number}: {tablet.title}")
            self.reader_text.setText(tablet.text)
        else:
            rule = rules.tablets[self.selected]
            self.reader_title.setText(f"Tablet {tablet.number}: locked")
            in_order = self.selected == 0 or self.tablets[self.selected - 1].number in inventory.tablets
            self.reader_text.setText("To unlock it you need: " + rule.describe_needs(inventory, rules)
                                     + ("" if in_order else ". The tablets open in order."))
        # The story starts under its title, however many lines the title took.
        title_rows = self.reader_title.textNode.getNumRows()
        self.reader_text.setPos(self.reader[0], 0.55 - BODY_TEXT * 1.05 * title_rows - 0.06)

    def update(self, dt_s):
        super().update(dt_s)
        for gem in self.gems:
            gem.setH(self.elapsed_s * 45)
        controls = self.services.controls
        moves = {"left": -1, "right": 1, "up": -3, "down": 3}
        for action, delta in moves.items():
            if controls.consume(action):
                self.selected = (self.selected + delta) % len(self.tiles)
                self.services.audio.play("move")
                self._paint()
        if controls.consume("select"):
            unlocked = self.tablets[self.selected].number in self.services.inventory.tablets
            self.services.audio.play("tablet" if unlocked else "refuse")
        if controls.consume("back"):
            self.services.flow.go("Ship")
