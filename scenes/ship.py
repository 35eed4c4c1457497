"""The ship: the patient's base, anchored off the island, and the menu of the whole game."""
from __future__ import annotations

import math

from assets import shapes
from game.avatar import Avatar
from game.hud import BODY_TEXT, GREEN, GREY, WHITE, YELLOW
from game.suggestion import suggest_next
from game.units import number, quantity
from scenes.base import Scene

WOOD = (0.55, 0.36, 0.2)
WOOD_DARK = (0.4, 0.25, 0.13)
SAIL = (0.96, 0.93, 0.85)
SEA = (0.08, 0.38, 0.62)
PANEL_WIDTH = 1.2          # the two side panels leave the middle free: the island ahead, the deck below


def build_ship(parent):
    """A small sailing ship: deck planks, railings, a mast with sail, a wheel and a treasure chest."""
    ship = parent.attachNewNode("ship")
    hull = shapes.box(6.0, 16.0, 1.6, WOOD_DARK)
    hull.reparentTo(ship)
    hull.setZ(-1.6)
    for i in range(12):   # planks, alternating shades so the deck reads as wood
        plank = shapes.box(0.48, 15.6, 0.06, WOOD if i % 2 else (0.6, 0.4, 0.22))
        plank.reparentTo(ship)
        plank.setX(-2.75 + i * 0.5)
    for side in (-1, 1):
        rail = shapes.box(0.12, 15.6, 0.1, WOOD_DARK)
        rail.reparentTo(ship)
        rail.setPos(side * 2.95, 0, 1.0)
        for j in range(9):
            post = shapes.box(0.12, 0.12, 1.0, WOOD_DARK)
            post.reparentTo(ship)
            post.setPos(side * 2.95, -7.6 + j * 1.9, 0)
    bow = shapes.cylinder(3.0, 1.0, WOOD_DARK, segments=3, radius_top=2.6)
    bow.reparentTo(ship)
    bow.setPos(0, 8.8, -1.6)
    bow.setScale(1.0, 1.2, 1.6)
    bow.setH(30)
    mast = shapes.cylinder(0.2, 11.0, WOOD_DARK)
    mast.reparentTo(ship)
    mast.setY(1.5)
    yard = shapes.box(6.5, 0.2, 0.2, WOOD_DARK)
    yard.reparentTo(ship)
    yard.setPos(0, 1.5, 9.5)
    # At anchor the sail is furled on its yard, which also keeps the view to the island open.
    sail = shapes.cylinder(0.32, 6.0, SAIL, segments=10)
    sail.reparentTo(ship)
    sail.setPos(-3.0, 1.5, 9.2)
    sail.setR(90)
    anchor_line = shapes.cylinder(0.05, 6.0, (0.3, 0.25, 0.2), segments=5)
    anchor_line.reparentTo(ship)
    anchor_line.setPos(1.2, 8.5, -4.5)
    anchor_line.setP(25)
    nest = shapes.cylinder(0.7, 0.6, WOOD, radius_top=0.8)
    nest.reparentTo(ship)
    nest.setPos(0, 1.5, 10.2)
    wheel = ship.attachNewNode("wheel")
    wheel.setPos(0, -5.5, 1.3)
    for k in range(8):
        spoke = shapes.box(0.06, 0.06, 0.9, WOOD_DARK, centred_z=True)
        spoke.reparentTo(wheel)
        spoke.setR(k * 22.5)
    hub = shapes.cylinder(0.35, 0.1, WOOD, segments=16)
    hub.reparentTo(wheel)
    hub.setP(90)
    stand = shapes.box(0.25, 0.25, 1.3, WOOD_DARK)
    stand.reparentTo(ship)
    stand.setPos(0, -5.6, 0)
    chest = shapes.box(1.2, 0.8, 0.7, (0.5, 0.28, 0.1))
    chest.reparentTo(ship)
    chest.setPos(1.6, -2.5, 0.06)
    lid = shapes.box(1.25, 0.85, 0.2, (0.8, 0.6, 0.15))
    lid.reparentTo(chest)
    lid.setZ(0.7)
    return ship


def build_distant_island(parent):
    island = parent.attachNewNode("distant-island")
    shapes.disc(60, (0.93, 0.85, 0.6)).reparentTo(island)
    hill = shapes.cylinder(48, 22, (0.2, 0.55, 0.25), segments=14, radius_top=8)
    hill.reparentTo(island)
    peak = shapes.cylinder(18, 34, (0.45, 0.42, 0.38), segments=7, radius_top=3)
    peak.reparentTo(island)
    peak.setPos(15, 10, 0)
    for k in range(9):
        angle = k * 40
        trunk = shapes.cylinder(0.6, 9, (0.5, 0.35, 0.2), segments=5)
        trunk.reparentTo(island)
        trunk.setPos(52 * math.cos(math.radians(angle)), 52 * math.sin(math.radians(angle)), 0)
        crown = shapes.sphere(3.2, (0.1, 0.5, 0.15), rings=4, segments=6)
        crown.reparentTo(trunk)
        crown.setZ(9)
    return island


class ShipScene(Scene):
    name = "ship"
    body_menus = True

    def setup(self, award=None, **_):
        services = self.services
        self.add_lights()
        sea = shapes.disc(900, SEA)
        sea.reparentTo(self.world)
        sea.setZ(-0.9)
        self.ship = build_ship(self.world)
        island = build_distant_island(self.world)
        island.setPos(-8, 250, -1)
        self.avatar = Avatar(self.world, services.skeleton)
        self.avatar.root.setPos(-1.2, -1.0, 0.06)
        self.avatar.root.setH(200)
        services.camera.setPos(2.5, -14.5, 4.6)
        services.camera.lookAt(-1.0, 10, 3.2)

        hud = self.hud
        hud.title("Your ship, anchored off Magupta")
        self.suggestion = suggest_next(list(services.minigames), services.inventory.history)
        items = [("island", "Go to the island"), ("inventory", "Inventory and story"),
                 ("progress", "Your progress"), ("configure", "Configure (therapist)")]
        if self.suggestion:
            items.insert(0, ("suggested", f"Next: {services.minigames[self.suggestion[0]].cls.name}"))
        items.append(("quit", "Quit"))
        left = -services.aspect + 0.06
        menu_panel = hud.panel(left, left + PANEL_WIDTH, 0.0, 0.62)
        self.menu = hud.menu(items, pos=(left + PANEL_WIDTH / 2, 0.5), width=PANEL_WIDTH - 0.1, scale=0.075)
        menu_panel["frameSize"] = (left, left + PANEL_WIDTH, 0.5 - self.menu.height - 0.04, 0.62)
        self._status_panel(award)
        services.audio.ambience("surf")

    def _status_panel(self, award):
        services, hud = self.services, self.hud
        right = services.aspect - 0.06
        x0 = right - PANEL_WIDTH
        self.status_panel = hud.panel(x0, right, -0.3, 0.62)
        rules, inventory = services.rules, services.inventory
        y = 0.5
        if award is not None:
            hud.text("You brought back", (x0 + 0.06, y), fg=YELLOW, align="left")
            y -= 0.1
            for kind, count in award.artifacts.items():
                hud.text(f"{count} × {rules.artifacts[kind].label}", (x0 + 0.1, y), fg=WHITE, align="left")
                y -= 0.085
            if not award.artifacts:
                hud.text("nothing this time", (x0 + 0.1, y), fg=GREY, align="left")
                y -= 0.085
            if award.bonus_points:
                hud.text(f"Set bonus: +{award.bonus_points:g} points", (x0 + 0.1, y), fg=GREEN, align="left")
                y -= 0.085
            for tablet in award.new_tablets:
                hud.text(f"Tablet {tablet} unlocked!", (x0 + 0.1, y), fg=GREEN, align="left")
                y -= 0.085
            y -= 0.05
        hud.text(f"Points: {inventory.points(rules):g}", (x0 + 0.06, y), align="left")
        y -= 0.09
        hud.text(f"Tablets: {len(inventory.tablets)} of 9", (x0 + 0.06, y), align="left")
        y -= 0.09
        from profiles.parameters import PARAMETERS
        for name, start, now in services.profile.progress()[:2]:     # the patient's own progress, in plain words
            p = PARAMETERS[name]
            hud.text(f"{p.label}: {number(start)} → {quantity(now, p.unit)}", (x0 + 0.06, y), fg=GREEN, align="left",
                     scale=BODY_TEXT * 0.9, wordwrap=17)
            y -= 0.085
        upcoming = rules.next_tablet(inventory)
        if upcoming:
            hud.text(f"Tablet {upcoming.number} needs:", (x0 + 0.06, y), fg=GREY, align="left")
            needs = hud.text(upcoming.describe_needs(inventory, rules), (x0 + 0.06, y - 0.085), fg=GREY,
                             align="left", scale=BODY_TEXT * 0.9, wordwrap=16)
            y -= 0.085 + 0.075 * needs.textNode.getNumRows()
        self.status_panel["frameSize"] = (x0, right, y - 0.04, 0.62)
        if self.suggestion:
            game = services.minigames[self.suggestion[0]].cls
            hud.panel(-1.2, 1.2, -0.97, -0.8, colour=(0, 0, 0, 0.6))
            hud.text(f"Suggested: {game.name} ({self.suggestion[1]})", (0, -0.91), fg=YELLOW)

    def update(self, dt_s):
        super().update(dt_s)
        self.avatar.follow(self.services.bus)
        self.ship.setR(0.6 * math.sin(self.elapsed_s * 0.7))      # a gentle swell
        self.ship.setP(0.4 * math.sin(self.elapsed_s * 0.5 + 1.0))
        choice = self.menu.update(self.services.controls, self.pointer, dt_s)
        self.chose(self.menu, choice)
        if choice:
            self.services.audio.play("select")
        if choice == "island":
            self.services.flow.go("Island")
        elif choice == "suggested":
            self.services.flow.go("Island", travel_to=self.suggestion[0])
        elif choice == "inventory":
            self.services.flow.go("Inventory")
        elif choice == "progress":
            self.services.flow.go("Progress")
        elif choice == "configure":
            self.services.flow.go("Configure")
        elif choice == "quit":
            self.services.quit()
        elif self.services.controls.consume("back"):
            pass   # Esc on the ship does nothing: quitting is an explicit menu choice

    def teardown(self):
        self.menu.destroy()
