"""What a scene of the game flow may use: the app hands each scene this, never itself (as mini-games get theirs).

A scene reads the patient's signals, the controls and the profile here, moves the flow, and draws under the
roots it is given::

    class Harbour(Scene):
        name = "harbour"

        def setup(self, **_):
            services = self.services
            self.hud.title(f"The harbour, {services.profile.alias}")
            services.camera.setPos(0, -10, 2)

        def update(self, dt_s):
            super().update(dt_s)
            if self.services.controls.consume("back"):
                self.services.flow.go("Ship")
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from game.calibration_service import CalibrationService


@dataclass
class SceneServices:
    # --- where a scene draws ------------------------------------------------------------------------------------
    render: Any                 # NodePath: the 3D root; a scene attaches its world here and lights it
    aspect2d: Any               # NodePath: the 2D root its Hud lives under
    camera: Any                 # NodePath: the camera, for the scene to place
    aspect: float               # width / height of the window: the 2D layer spans -aspect..aspect
    set_background: Callable[..., None]   # set_background(r, g, b, a)
    skeleton: Any               # game.avatar's skeleton, for an Avatar in the scene
    # --- what the player does -----------------------------------------------------------------------------------
    controls: Any               # game.controls.Controls: consume(action), held(action), inject(action) ...
    flow: Any                   # game.flow.GameFlow: go(state, **kwargs)
    bus: Any                    # input_plugins.bus.SignalBus: value(name), fresh(name), lost(names)
    bus_reader: Any             # input_plugins.bus.BusReader: the read-only view a mini-game gets
    quit: Callable[[], None]    # end the session (the ship's Quit)
    # --- the patient --------------------------------------------------------------------------------------------
    profile: Any                # profiles.Profile: alias, baselines, goals, values(), log(...) ...
    store: Any                  # profiles.store.ProfileStore: folder(patient) for files kept with the profile
    save_profile: Callable[[], None]      # write the profile (inventory, settings, results included)
    inventory: Any              # game.rewards.Inventory
    rules: Any                  # game.rewards.RewardRules: artifacts, tablets, grant(...)
    settings: dict[str, dict]   # the therapist's values per mini-game (saved with the profile)
    results: dict[str, dict]    # each mini-game's measures from last time (saved with the profile)
    # --- the session --------------------------------------------------------------------------------------------
    session: Any                # profiles.session_log.SessionLog: event(kind, **fields)
    record_movement: Callable[[str, str, dict], None]   # (game, kind, fields): event log and movement tables
    audio: Any                  # game.audio.Audio: play(name), ambience(name)
    notices: Any                # game.notices.NoticeBoard: post(text)
    # --- what the scenes show -----------------------------------------------------------------------------------
    minigames: dict[str, Any]   # id -> discovered entry (``.cls`` the MiniGame class)
    calibration: CalibrationService       # skeleton capture, calibration and replay
    scripted: bool              # a stepped clock (autoplay, tests): shorter calibration trials
    haptics: Any = None         # game.haptics_service.HapticsService (the Configure editor's); None: no feedback
