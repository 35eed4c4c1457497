"""What every scene shares: a 3D root, a HUD layer, lights, and enter/update/exit hooks."""
from __future__ import annotations

from typing import Any

from panda3d.core import AmbientLight, DirectionalLight, NodePath, Vec4

from game.body_pointer import BodyPointer
from game.hud import Hud
from game.scene_services import SceneServices


class Scene:
    """Subclasses set ``name`` and override ``setup``, ``update`` and, when needed, ``teardown``; they use
    ``self.services`` (a `game.scene_services.SceneServices`), never the app."""

    name = "scene"
    background = (0.55, 0.78, 0.95, 1.0)
    #: the scene's menus can be driven by the body (the patient's technique, `game.body_pointer`): ``self.pointer``
    body_menus = False

    def __init__(self, services: SceneServices) -> None:
        self.services = services
        self.world: NodePath | None = None
        self.hud: Hud | None = None
        self.elapsed_s = 0.0
        self.pointer: BodyPointer | None = None

    def enter(self, **kwargs: Any) -> None:
        # Notices belong to the scene that posted them: what the last scene said does not follow the player.
        self.services.notices.scene_changed()
        self.world = self.services.render.attachNewNode(f"scene-{self.name}")
        self.hud = Hud(self.services.aspect2d, self.services.aspect)
        self.services.set_background(*self.background)
        # The patient's own technique, read at every entry (a change on the Configure screen applies at once);
        # None when it is off: the menus take keys and the mouse only.
        self.pointer = BodyPointer.for_profile(self.services.bus, self.services.profile, self.services.aspect) \
            if self.body_menus else None
        self.setup(**kwargs)

    def setup(self, **kwargs: Any) -> None:
        pass

    def update(self, dt_s: float) -> None:
        self.elapsed_s += dt_s

    def teardown(self) -> None:
        pass

    def exit(self) -> None:
        self.teardown()
        self.services.render.clearLight()
        self.world.removeNode()
        self.hud.clear()

    # --- helpers ---------------------------------------------------------------------------------
    def add_lights(self, sun_hpr=(30, -50, 0), sun=(1.0, 0.95, 0.85), ambient=(0.45, 0.48, 0.55)) -> None:
        sun_light = DirectionalLight("sun")
        sun_light.setColor(Vec4(*sun, 1))
        sun_np = self.world.attachNewNode(sun_light)
        sun_np.setHpr(*sun_hpr)
        ambient_light = AmbientLight("ambient")
        ambient_light.setColor(Vec4(*ambient, 1))
        self.services.render.setLight(sun_np)
        self.services.render.setLight(self.world.attachNewNode(ambient_light))

    def chose(self, menu: Any, choice: str | None) -> None:
        """Note a menu choice the body made (hover and dwell) in the session's events: how often a patient chooses
        without the keys is something the therapist asks about."""
        if choice and getattr(menu, "chosen_by", None) == "body" and self.pointer is not None:
            self.services.session.event("body_choice", scene=self.name, choice=choice,
                                        technique=self.pointer.technique_name, arm=self.pointer.side)

    def autoplay_menu_choice(self) -> Any:
        """The Menu a scripted patient should use on this scene (or None)."""
        return getattr(self, "menu", None)
