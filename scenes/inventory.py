"""The inventory on the ship: artifacts by type and value, and the nine story tablets.

Arrows move between tablets, Enter reads an unlocked one, Esc returns to the ship.
"""
from __future__ import annotations

from direct.gui.DirectGui import DirectFrame

from assets import shapes
from game.hud import BODY_TEXT, GREEN, GREY, HIGHLIGHT, WHITE, YELLOW
from game.story import load_tablets
from scenes.base import Scene

UNLOCKED = (0.55, 0.47, 0.32, 0.95)
LOCKED = (0.2, 0.2, 0.22, 0.95)


class InventoryScene(Scene):
    name = "inventory"
    background = (0.16, 0.1, 0.06, 1)

    def setup(self, **_):
        services, hud = self.services, self.hud
        rules, inventory = services.rules, services.inventory
        self.tablets = load_tablets()
        self.add_lights()
        services.camera.setPos(0.3, -6, 3.4)
        services.camera.lookAt(0.3, 4, 2.6)      # the table sits low on the screen, under the tablets
        table = shapes.box(7, 3, 0.3, (0.4, 0.24, 0.12))
        table.reparentTo(self.world)
        table.setPos(0, 4, 0)
        self.gems = []
        for i, (key, kind) in enumerate(rules.artifacts.items()):
            gem = shapes.octahedron(0.25 + 0.05 * kind.value ** 0.5, kind.colour)
            gem.reparentTo(self.world)
            gem.setPos(-2.4 + i * 1.6, 4, 0.9)
            if not inventory.counts.get(key):
                gem.setColorScale(0.3, 0.3, 0.3, 1)
            self.gems.append(gem)

        hud.title("Inventory and the story of Magupta")
        left = -services.aspect + 0.06
        hud.panel(left, left + 1.3, -0.95, 0.66)
        hud.text("Artifacts", (left + 0.65, 0.55), fg=YELLOW, scale=0.09)
        y = 0.42
        for key, kind in rules.artifacts.items():
            count = inventory.counts.get(key, 0)
            DirectFrame(parent=hud.root, frameColor=(*kind.colour, 1), frameSize=(-0.035, 0.035, -0.035, 0.035),
                        pos=(left + 0.09, 0, y + 0.02))
            hud.text(f"{kind.label}", (left + 0.16, y), align="left")
            hud.text(f"{count} x {kind.value} pts  (set in {rules.set_size - count % rules.set_size})",
                     (left + 0.16, y - 0.08), align="left", fg=GREY, scale=BODY_TEXT * 0.9)
            y -= 0.2
        hud.text(f"Set bonuses: {inventory.bonus_points:g} pts", (left + 0.06, y), align="left", fg=GREEN)
        hud.text(f"Total: {inventory.points(rules):g} points", (left + 0.06, y - 0.1), align="left", fg=YELLOW)

        self.tiles = []
        x0, y0, size = -0.05, 0.42, 0.3
        for i, tablet in enumerate(self.tablets):
            col, row = i % 3, i // 3
            unlocked = tablet.number in inventory.tablets
            tile = DirectFrame(parent=hud.root, frameColor=UNLOCKED if unlocked else LOCKED,
                               frameSize=(-size / 2, size / 2, -size / 2, size / 2),
                               pos=(x0 + col * (size + 0.05), 0, y0 - row * (size + 0.05)))
            hud.text(str(tablet.number), (0, 0.02), scale=0.1, fg=WHITE if unlocked else GREY, parent=tile)
            hud.text("open" if unlocked else "locked", (0, -0.1), scale=0.066, fg=GREEN if unlocked else GREY,
                     parent=tile)
            self.tiles.append(tile)
        self.selected = 0
        reader_left = x0 + 3 * (size + 0.05) - 0.1
        self.reader_left = reader_left
        hud.panel(reader_left, services.aspect - 0.06, -0.95, 0.66)
        self.reader_title = hud.text("", ((reader_left + services.aspect) / 2, 0.55), fg=YELLOW, scale=0.075,
                                     wordwrap=(services.aspect - reader_left - 0.1) / 0.075)
        self.reader_text = hud.text("", (reader_left + 0.05, 0.33), align="left",
                                    wordwrap=(services.aspect - reader_left - 0.15) / 0.07, scale=0.07)
        hud.text("Arrows choose a tablet   Enter reads   Esc ship", (0, -0.75), fg=GREY, scale=0.066)
        self._paint()

    def _paint(self) -> None:
        rules, inventory = self.services.rules, self.services.inventory
        for i, tile in enumerate(self.tiles):
            tile.setScale(1.1 if i == self.selected else 1.0)
            unlocked = self.tablets[i].number in inventory.tablets
            tile["frameColor"] = HIGHLIGHT if i == self.selected else (UNLOCKED if unlocked else LOCKED)
        tablet = self.tablets[self.selected]
        if tablet.number in inventory.tablets:
            self.reader_title.setText(f"Tablet {tablet.number}\n{tablet.title}")
            self.reader_text.setText(tablet.text)
        else:
            rule = rules.tablets[self.selected]
            self.reader_title.setText(f"Tablet {tablet.number}\nlocked")
            in_order = self.selected == 0 or self.tablets[self.selected - 1].number in inventory.tablets
            self.reader_text.setText("To unlock it you need: " + rule.describe_needs(inventory, rules)
                                     + ("" if in_order else ". The tablets open in order."))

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
