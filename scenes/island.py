"""The island: a procedurally generated tropical island to roam, with a map that travels to mini-games.

Walk with W/S or the arrows, turn with A/D or by dragging the mouse, M opens the map, Esc sails back
to the ship. Walking into a mini-game's symbol starts it.
"""
from __future__ import annotations

import math

import numpy as np
from direct.gui.DirectGui import DirectFrame
from panda3d.core import Texture, TransparencyAttrib
from scipy.ndimage import zoom

from assets import shapes
from assets.terrain import SITES, SPAWN, Island, scatter
from game.avatar import Avatar
from game.hud import BODY_TEXT, TITLE_BAR_BOTTOM, YELLOW, destroy_widgets
from scenes import island_props as props
from scenes.base import Scene

WALK_SPEED_M_S = 7.0       # brisk: the island is large and roaming is a reward, not an exercise
TURN_DPS = 90.0
MOUSE_TURN_DEG = 120.0     # heading change for dragging across the whole window
MAP_PIXELS = 256
SPAWN_HEADING_DEG = 30.0   # fresh off the boat, facing the temple hill along the beach
TOUCH_RADIUS_M = 3.2       # how close the player must come to a symbol to start its game
CAMERA_BACK_M, CAMERA_UP_M = 11.0, 5.5
LOOK_AHEAD_M = 10.0        # the camera looks past the player, so the way ahead fills the screen
SYMBOL_COLOURS = [(1.0, 0.8, 0.1), (0.2, 0.9, 1.0), (1.0, 0.4, 0.8), (0.5, 1.0, 0.3), (1.0, 0.55, 0.2)]
_ISLAND_CACHE: dict[int, Island] = {}


def island_for(seed: int) -> Island:
    """The island is the same every visit (seeded); generate it once per process."""
    if seed not in _ISLAND_CACHE:
        _ISLAND_CACHE[seed] = Island.generate(seed)
    return _ISLAND_CACHE[seed]


def symbol_sites(island: Island, game_ids_and_sites: list[tuple[str, str]]) -> dict[str, tuple[float, float]]:
    """Where each mini-game's symbol stands: its named site, or the next free spot."""
    taken, placed, free_index = set(), {}, 0
    for game_id, site in game_ids_and_sites:
        if site in SITES and site not in taken:
            placed[game_id] = SITES[site]
            taken.add(site)
        else:
            placed[game_id] = island.site_position("", free_index)
            free_index += 1
    return placed


class IslandScene(Scene):
    name = "island"
    body_menus = True           # the map's travel menu

    def setup(self, travel_to: str | None = None, **_):
        services = self.services
        self.island = island_for(seed=1)
        self.add_lights(sun_hpr=(-40, -40, 0), sun=(0.85, 0.8, 0.7), ambient=(0.35, 0.38, 0.45))
        terrain = shapes.height_field(self.island.heights, self.island.extent_m, self.island.colours())
        terrain.reparentTo(self.world)
        water = shapes.disc(1200, (0.1, 0.45, 0.72, 0.72), segments=32)
        water.reparentTo(self.world)
        water.setTransparency(TransparencyAttrib.MAlpha)
        water.setZ(0.05)
        self._build_landmarks()
        self.sites = symbol_sites(self.island, [(g, e.cls.site) for g, e in services.minigames.items()])
        self.symbols = {}
        for i, (game_id, (x, y)) in enumerate(self.sites.items()):
            node = props.symbol(self.world, x, y, self.island.height_at(x, y), services.minigames[game_id].cls.name,
                                SYMBOL_COLOURS[i % len(SYMBOL_COLOURS)])
            self.symbols[game_id] = node
        self.avatar = Avatar(self.world, services.skeleton)
        self.player_xy = np.array(SPAWN, dtype=float)
        self.heading_deg = SPAWN_HEADING_DEG
        self.walk_phase = 0.0
        self.map_open = False
        self.map_layer = None
        self.travel_menu = None

        hud = self.hud
        hud.title("The island of Magupta")
        hud.panel(-services.aspect, services.aspect, -1.0, -0.8, colour=(0, 0, 0, 0.6))
        hud.text("W/S walk   A/D turn   drag mouse to look   M map   Esc ship", (0, -0.92), scale=BODY_TEXT * 0.95)
        # The prompt has its own dark backing: it may stand over sky, sand or sea.
        self.prompt_panel = hud.panel(-0.1, 0.1, 0.585, 0.68, colour=(0, 0, 0, 0.65))
        self.prompt = hud.text("", (0, 0.61), fg=YELLOW, parent=self.prompt_panel)
        self.prompt_panel.hide()
        if travel_to in self.sites:
            self.travel(travel_to)
        self._place_player()
        services.audio.ambience("surf")

    def _build_landmarks(self):
        island, world = self.island, self.world
        tx, ty = SITES["temple"]
        props.temple(world, tx, ty + 14, island.height_at(tx, ty) - 0.5, heading_deg=0)
        cx, cy = SITES["cliff"]
        props.cliff_of_cronos(world, cx, cy, island.height_at(cx, cy) - 0.5)
        bx, by = SITES["beach"]
        props.wind_pipes(world, bx + 6, by + 8, island.height_at(bx, by) - 0.2, heading_deg=30)
        lx, ly = SITES["lagoon"]
        props.pier(world, lx - 10, ly - 8, 0.0, heading_deg=135)
        vegetation = world.attachNewNode("vegetation")
        clear = list(SITES.values()) + [SPAWN]
        for k, (x, y, z) in enumerate(scatter(island, 70, seed=5, min_h=1.0, max_h=14.0, keep_clear=clear)):
            props.palm(vegetation, x, y, z - 0.2, height_m=7 + (k % 4), lean_deg=8 + (k % 5) * 4,
                       heading_deg=k * 47 % 360)
        for k, (x, y, z) in enumerate(scatter(island, 60, seed=9, min_h=2.5, max_h=20.0, keep_clear=clear)):
            props.bush(vegetation, x, y, z, 1.2 + (k % 3) * 0.5)
        vegetation.flattenStrong()   # one batch instead of hundreds: the software renderer thanks us

    # --- moving ----------------------------------------------------------------------------------
    def travel(self, game_id: str) -> None:
        """Stand a few metres in front of ``game_id``'s symbol, facing it (the map's transfer)."""
        x, y = self.sites[game_id]
        away = np.array(SPAWN) - np.array([x, y])
        away = away / (np.linalg.norm(away) or 1.0)
        self.player_xy = np.array([x, y]) + away * 11.0
        self.heading_deg = math.degrees(math.atan2(-(x - self.player_xy[0]), y - self.player_xy[1]))
        self.services.session.event("travel", game=game_id)

    def _place_player(self) -> None:
        x, y = self.player_xy
        z = max(self.island.height_at(x, y), 0.0)
        self.avatar.root.setPos(x, y, z)
        self.avatar.root.setH(self.heading_deg)
        rad = math.radians(self.heading_deg)
        back = np.array([math.sin(rad), -math.cos(rad)]) * CAMERA_BACK_M
        cam_x, cam_y = x + back[0], y + back[1]
        cam_z = max(z + CAMERA_UP_M, self.island.height_at(cam_x, cam_y) + 1.5)
        self.services.camera.setPos(cam_x, cam_y, cam_z)
        ahead_x, ahead_y = x - back[0] / CAMERA_BACK_M * LOOK_AHEAD_M, y - back[1] / CAMERA_BACK_M * LOOK_AHEAD_M
        self.services.camera.lookAt(ahead_x, ahead_y, max(z, self.island.height_at(ahead_x, ahead_y)) + 2.0)

    def _walk(self, dt_s: float) -> None:
        controls = self.services.controls
        turn = controls.held("left") - controls.held("right")
        forward = controls.held("up") - 0.6 * controls.held("down")
        bus = self.services.bus
        if bus.fresh("pointer.velocity"):      # a SpaceNavigator or the Hydra's stick steers too
            velocity = bus.value("pointer.velocity")
            forward = max(-0.6, min(1.0, forward + velocity[1]))
            turn = max(-1.0, min(1.0, turn + velocity[3]))
        self.heading_deg += turn * TURN_DPS * dt_s + controls.mouse_drag_x * MOUSE_TURN_DEG
        if forward:
            rad = math.radians(self.heading_deg)
            step = np.array([-math.sin(rad), math.cos(rad)]) * forward * WALK_SPEED_M_S * dt_s
            target = self.player_xy + step
            # Stay on the island: wading into shallow water is fine, swimming away is not.
            if self.island.height_at(*target) > -0.8:
                self.player_xy = target
            self.walk_phase += dt_s * 1.8
            swing = 30 * math.sin(self.walk_phase * 2 * math.pi)
            self.avatar.apply_pose({"thigh_l": (0, swing, 0), "thigh_r": (0, -swing, 0),
                                    "upper_arm_l": (0, -swing * 0.7, 0), "upper_arm_r": (0, swing * 0.7, 0)})
        else:
            self.avatar.apply_pose({k: (0, 0, 0) for k in ("thigh_l", "thigh_r", "upper_arm_l", "upper_arm_r")})
        self._place_player()

    def nearest_symbol(self) -> tuple[str, float] | None:
        if not self.sites:
            return None
        return min(((g, float(np.hypot(*(self.player_xy - np.array(p))))) for g, p in self.sites.items()),
                   key=lambda item: item[1])

    # --- the map ---------------------------------------------------------------------------------
    def open_map(self) -> None:
        services, hud = self.services, self.hud
        self.map_open = True
        self._prompt("")            # the map covers the view the prompt was about
        self.map_layer = hud.root.attachNewNode("map")
        # Panda's texture rows start at the bottom, and the software renderer wants power-of-two sizes.
        image = np.flipud(self.island.map_image())
        image = zoom(image, (MAP_PIXELS / image.shape[0], MAP_PIXELS / image.shape[1], 1), order=1)
        texture = Texture("island-map")
        texture.setup2dTexture(image.shape[1], image.shape[0], Texture.T_unsigned_byte, Texture.F_rgb)
        texture.setRamImageAs(np.ascontiguousarray(image).tobytes(), "RGB")
        # Between the title bar and the key line at the bottom.
        # The menu keeps its width at the right; the map takes what is left of the height and the width.
        menu_width = 1.3
        menu_x = services.aspect - 0.08 - menu_width / 2
        size = min(0.72, (2 * services.aspect - menu_width - 0.3) / 2)
        cx, cy = -services.aspect + 0.08 + size, -0.05
        DirectFrame(parent=self.map_layer, frameColor=(0, 0, 0, 0.85),
                    frameSize=(-services.aspect, services.aspect, -0.8, TITLE_BAR_BOTTOM))
        DirectFrame(parent=self.map_layer, image=texture, image_scale=(size, 1, size), pos=(cx, 0, cy),
                    frameColor=(0, 0, 0, 0))
        half = self.island.extent_m / 2

        def to_map(x, y):
            return cx + x / half * size, cy + y / half * size

        for game_id, (x, y) in self.sites.items():
            mx, my = to_map(x, y)
            DirectFrame(parent=self.map_layer, frameColor=(1, 0.85, 0.1, 1), frameSize=(-0.03, 0.03, -0.03, 0.03),
                        pos=(mx, 0, my))
            hud.text(services.minigames[game_id].cls.name, (mx, my + 0.05), scale=0.066, parent=self.map_layer)
        px, py = to_map(*self.player_xy)
        DirectFrame(parent=self.map_layer, frameColor=(1, 0.2, 0.2, 1), frameSize=(-0.025, 0.025, -0.025, 0.025),
                    pos=(px, 0, py))
        hud.text("you", (px, py - 0.09), scale=0.066, fg=(1, 0.5, 0.5, 1), parent=self.map_layer)
        items = [(g, f"Travel to {services.minigames[g].cls.name}") for g in self.sites] + [("close", "Close the map")]
        hud.text("Map of the island", (menu_x, 0.58), fg=YELLOW, scale=0.1, parent=self.map_layer)
        self.travel_menu = hud.menu(items, pos=(menu_x, 0.42), width=menu_width, scale=0.075)
        self.travel_menu.root.reparentTo(self.map_layer)

    def close_map(self) -> None:
        self.map_open = False
        if self.travel_menu is not None:
            # Its buttons stay in DirectGUI's registry, and through their commands the menu and its body pointer,
            # unless destroyed: removing the layer is not enough (the hour-long soak counted one menu per map).
            self.travel_menu.destroy()
        if self.map_layer is not None:
            destroy_widgets(self.map_layer)     # the map's panels and texts are DirectGUI widgets too
            self.map_layer.removeNode()
        self.map_layer = self.travel_menu = None

    # --- frame -----------------------------------------------------------------------------------
    def update(self, dt_s):
        super().update(dt_s)
        services, controls = self.services, self.services.controls
        for node in self.symbols.values():
            node.getPythonTag("gem").setH(self.elapsed_s * 60)
        if self.map_open:
            choice = self.travel_menu.update(controls, self.pointer, dt_s)
            self.chose(self.travel_menu, choice)
            if controls.consume("back") or controls.consume("map") or choice == "close":
                self.close_map()
            elif choice:
                services.audio.play("select")
                self.close_map()
                self.travel(choice)
                self._place_player()
            return
        if controls.consume("back"):
            services.flow.go("Ship")
            return
        if controls.consume("map"):
            self.open_map()
            return
        self._walk(dt_s)
        nearest = self.nearest_symbol()
        if nearest and nearest[1] < TOUCH_RADIUS_M:
            services.audio.play("start")
            services.flow.go("MiniGame", game=nearest[0])
        elif nearest and nearest[1] < 25:
            self._prompt(f"{services.minigames[nearest[0]].cls.name}: walk into the symbol to start")
        else:
            self._prompt("")

    def _prompt(self, text: str) -> None:
        if text == getattr(self, "_prompt_text", None):
            return
        self._prompt_text = text
        self.prompt.setText(text)
        if not text:
            self.prompt_panel.hide()
            return
        half = self.prompt.textNode.getWidth() * BODY_TEXT / 2 + 0.05
        self.prompt_panel["frameSize"] = (-half, half, 0.585, 0.68)
        self.prompt_panel.show()

    def teardown(self):
        self.close_map()
        # The tag's NodePath keeps the whole island world alive after removal (a loop through C++ that
        # Python's collector cannot see: about 6 MB per visit in the soak), so it goes with the scene.
        for node in self.symbols.values():
            node.clearPythonTag("gem")
