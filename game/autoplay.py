"""The scripted patient of ``--autoplay``: walks ship -> island -> every mini-game -> ship -> inventory.

It plays the way a person does, by pressing the same actions (menu arrows, Enter, the map key, walking
forward), while the simulated patient's autopilot moves the body. It saves a screenshot of every scene
it visits, then configures, and quits.

Everything it waits for is counted in game time on the stepped clock, so a slow machine plays the same run,
only slower. A run that makes no progress (the same scene and step) for :data:`STALL_S` game seconds is
stalled: it is logged as a ``stalled`` event and the game quits. Work the game hands to a thread (the
calibration of a trial) is waited for without advancing the clock, so its wall time costs no game time.

On the last results screen the scripted patient chooses with the body, as a patient on the treadmill does: it raises
the arm on the button's side and holds it where the body pointer (`game.body_pointer`) shows "Sail to the ship",
correcting by what it sees on the screen, until the dwell ring is full (a screenshot is taken half-way). A profile
with the pointer off, or a rig without a simulated patient that can point, chooses with the keys as before.

On a markerless rig (a ``markerless_root`` publishing its cells on the bus) it also opens the Tab panel once in each
mini-game, after the mid-play screenshot, for a picture of each cell's and the fused stick figure, and Configure >
Tracking and measures for a picture of the measures table; on a marker rig the tour is unchanged.

With ``loop=True`` (``main.py --autoplay-loop``, the soak benchmark) the tour does not end: back on the ship with
everything visited, the director starts the same tour again, round after round, until ``--seconds`` stops the run::

    python main.py --headless --autoplay --autoplay-loop --seconds 3600
"""
from __future__ import annotations

import logging

log = logging.getLogger(__name__)

SETTLE_FRAMES = 4          # frames a scene is shown before its screenshot (the software renderer needs 2)
MINIGAME_MID_S = 8.0       # when the mid-play screenshot of a mini-game is taken
MINIGAME_TIMEOUT_S = 400.0  # a game the autopilot cannot finish is ended with Esc after this long
ISLAND_TIMEOUT_S = 30.0
STALL_S = 180.0             # game seconds in one scene and step, outside a mini-game, that count as a stall
POINT_TIMEOUT_S = 20.0      # choosing with the body that takes longer falls back to the keys (logged)
POINT_GAIN = 0.1            # of the aiming error corrected per frame (the scripted patient watches the cursor)
POINT_NEAR_M = 0.08         # corrections only once the wrist is this close to its aim (the arm has arrived)
POINT_CORRECTION_M = 0.15   # the largest correction of the aim it makes (a different arm length, a tracker's offset)


class Director:
    def __init__(self, app, play: list[str] | None = None, dwell_frames: int = SETTLE_FRAMES,
                 loop: bool = False) -> None:
        self.app = app
        self.loop = loop            # start the tour again when it is done, until --seconds stops the run
        self.round = 1
        self.dwell = max(SETTLE_FRAMES, dwell_frames)
        ids = list(app.minigames)
        unknown = [g for g in (play or []) if g not in ids]
        if unknown:
            raise SystemExit(f"--play: unknown mini-games {unknown}; installed: {ids}")
        self.plan = list(play) if play else ids
        self.todo = list(self.plan)
        self.visits: dict[str, int] = {}
        self._scene = None
        self.frames = 0
        self.time_s = 0.0
        self.step = 0
        self.log: list[str] = []
        self._progress: tuple = ()
        self._unchanged_s = 0.0
        self._aim_correction = None             # metres added to the aim while pointing (numpy array)
        self._pointing = False
        self._panel_shot = 0                    # the Tab panel's picture in a game: 1 opened, 2 taken
        self._tracking_seen = False             # Configure > Tracking and measures pictured (markerless rigs)

    def _markerless(self) -> bool:
        return self.app.bus.value("markerless.cells") is not None

    # --- helpers ---------------------------------------------------------------------------------
    def shot(self, tag: str) -> None:
        path = self.app.screenshot(tag)
        self.log.append(str(path))

    def choose(self, menu, key: str) -> None:
        """Press Down until ``key`` is highlighted, then Enter (one press per frame)."""
        target = menu.index_of(key)
        self.app.controls.inject("select" if menu.index == target else "down")

    def update(self, dt_s: float) -> None:
        scene = self.app.scene
        if scene is None:
            return
        if scene is not self._scene:
            self._stop_pointing()
            self._scene = scene
            self.visits[scene.name] = self.visits.get(scene.name, 0) + 1
            self.frames, self.time_s, self.step = 0, 0.0, 0
            self._panel_shot = 0
        self.frames += 1
        self.time_s += dt_s
        getattr(self, f"_on_{scene.name}")(scene)
        self._watch_progress(scene, dt_s)

    def _watch_progress(self, scene, dt_s: float) -> None:
        """Quit with a ``stalled`` event when the same scene and step last too long in game time."""
        progress = (id(scene), self.step, len(self.log))
        if progress != self._progress:
            self._progress, self._unchanged_s = progress, 0.0
            return
        self._unchanged_s += dt_s
        limit_s = MINIGAME_TIMEOUT_S + STALL_S if scene.name == "minigame" else STALL_S
        if self._unchanged_s > limit_s:
            log.error("autoplay stalled in %s at step %s for %.0f game seconds", scene.name, self.step,
                      self._unchanged_s)
            self.app.session.event("stalled", scene=scene.name, step=self.step, game_s=round(self._unchanged_s, 1))
            self.app.quit()

    # --- per scene -------------------------------------------------------------------------------
    def _on_ship(self, scene) -> None:
        if self.frames < self.dwell:
            return
        visit = self.visits["ship"]
        if self.step == 0:
            self.shot("start" if visit == 1 else f"visit{visit}")
            self.step = 1
        if self.todo and visit == 1:
            self.choose(scene.menu, "island")
        elif self.visits.get("inventory", 0) == 0:
            self.choose(scene.menu, "inventory")
        elif self.visits.get("progress", 0) == 0:
            self.choose(scene.menu, "progress")
        elif self.visits.get("configure", 0) == 0:
            self.choose(scene.menu, "configure")
        elif self.loop:
            self._next_round()
        else:
            log.info("autoplay done: %s", ", ".join(self.plan))
            self.app.quit()

    def _next_round(self) -> None:
        """The tour again from the ship, as if the ship had just been reached for the first time."""
        log.info("autoplay round %d done: %s", self.round, ", ".join(self.plan))
        self.app.session.event("autoplay_round", round=self.round, game_s=round(self.app.run_seconds(), 3))
        self.round += 1
        self.todo = list(self.plan)
        self.visits = {"ship": 1}

    def _on_island(self, scene) -> None:
        controls = self.app.controls
        if self.frames < self.dwell:
            return
        if self.step == 0:
            self.shot("arrive")
            self.step = 1
        if not self.todo:
            controls.inject("back")
            return
        target = self.todo[0]
        if self.step == 1:
            if not scene.map_open:
                controls.inject("map")
            else:
                self.step, self.frames = 2, 0
        elif self.step == 2 and self.frames >= self.dwell:
            if self.visits["island"] == 1 and self.frames == self.dwell:
                self.shot("map")
            if scene.map_open:
                self.choose(scene.travel_menu, target)
            else:
                self.step, self.frames = 3, 0
        elif self.step == 3:
            if self.visits["island"] == 1 and self.frames == self.dwell:
                self.shot("symbol")
            if self.frames > self.dwell:
                controls.hold("up")       # walk into the symbol
            if self.time_s > ISLAND_TIMEOUT_S:
                log.error("autoplay could not reach %s on the island", target)
                self.todo.pop(0)

    def _on_minigame(self, scene) -> None:
        hint = getattr(scene.game, "autopilot_hint", None)
        simulator = self.app.simulator
        if callable(hint) and simulator is not None:
            simulator.request_head(hint())            # the scripted patient watches the screen
        if self.frames == self.dwell:
            self.shot("start")
        elif abs(self.time_s - MINIGAME_MID_S) < 1e-6 or (self.step == 0 and self.time_s > MINIGAME_MID_S):
            self.shot("mid")
            self.step = 1
            if self._markerless():
                self.app.overlays.toggle_panel()       # painted by this frame's overlays, pictured on the next
                self._panel_shot = 1
        elif self._panel_shot == 1:
            self.shot("rig")
            self.app.overlays.toggle_panel()
            self._panel_shot = 2
        if scene.game.finished and self.step < 2:
            self.shot("end")
            self.step = 2
        if self.time_s > MINIGAME_TIMEOUT_S and not scene.ended:
            log.error("autoplay: %s did not finish in %s s; ending it", scene.game_id, MINIGAME_TIMEOUT_S)
            self.app.controls.inject("back")

    def _on_results(self, scene) -> None:
        if self.frames < self.dwell:
            return
        if self.step == 0:
            self.shot(scene.game_id)
            if self.todo and self.todo[0] == scene.game_id:
                self.todo.pop(0)
            self.step = 1
        target = "island" if self.todo else "ship"
        if target == "ship" and self.step in (1, 2) and self.point(scene, scene.menu, "ship"):
            return
        self.choose(scene.menu, target)

    # --- choosing with the body ------------------------------------------------------------------------------------
    def point(self, scene, menu, key: str) -> bool:
        """Aim the scripted patient's arm at ``key`` on ``menu`` for this frame; False when the body cannot choose
        here (the pointer is off, the rig's patient cannot point, or it took too long) and the keys must."""
        pointer, simulator = getattr(scene, "pointer", None), self.app.simulator
        request = getattr(simulator, "request_point", None)
        if pointer is None or request is None or self.step == 3:
            return False
        if self.time_s > POINT_TIMEOUT_S:
            log.warning("autoplay: the body did not choose %r in %.0f s; using the keys", key, POINT_TIMEOUT_S)
            self._stop_pointing()
            self.step = 3
            return False
        import numpy as np
        rect = next(r for r in menu.button_rects() if r.key == key)
        side = "left" if rect.x < 0 else "right"
        bus = self.app.bus
        hand, shoulder = (bus.value(f"hand.{side}.pos_m"), bus.value(f"shoulder.{side}.pos_m"))
        aim = pointer.hand_for((rect.x, rect.y), side)
        if aim is None or hand is None or shoulder is None:
            return True                        # nothing tracked yet: wait (the timeout still runs)
        if self._aim_correction is None:
            self._aim_correction = np.zeros(3)
        state = menu.pointer_state
        error = aim - np.asarray(hand, dtype=float)
        error[1] = 0.0
        if state is not None and state.active and state.side == side and np.linalg.norm(error) < POINT_NEAR_M:
            # Watch the cursor: once the arm has arrived, move the aim by a share of the miss (a person's small
            # correction of a reach), never while the arm is still on its way (that would wind the aim away).
            self._aim_correction = np.clip(self._aim_correction + POINT_GAIN * error, -POINT_CORRECTION_M,
                                           POINT_CORRECTION_M)
        elif state is None or not state.active:
            self._aim_correction *= 0.9         # lost the cursor: back towards the plain aim
        if state is not None and state.hovered == key and 0.45 <= state.progress <= 0.6 and self.step == 1:
            self.shot("dwell")                  # the ring half full
            self.step = 2
        request(side, tuple(float(v) for v in aim + self._aim_correction - np.asarray(shoulder, dtype=float)))
        self._pointing = True
        return True

    def _stop_pointing(self) -> None:
        if self._pointing:
            stop = getattr(self.app.simulator, "stop_pointing", None)
            if stop is not None:
                stop()
            self._pointing = False
            self._aim_correction = None

    def _on_inventory(self, scene) -> None:
        if self.frames < self.dwell:
            return
        if self.step == 0:
            self.shot("artifacts")
            self.step = 1
        elif self.step == 1:
            self.app.controls.inject("right")
            self.step, self.frames = 2, 0
        elif self.step == 2 and self.frames >= self.dwell:
            self.shot("tablet")
            self.app.controls.inject("back")
            self.step = 3

    def _on_progress(self, scene) -> None:
        if self.frames == self.dwell:
            self.shot("overview")
        elif self.frames > self.dwell:
            self.app.controls.inject("back")

    def _on_configure(self, scene) -> None:
        if self.frames < self.dwell:
            return
        if self.visits.get("calibration") and self.step < 7:
            self.step = 7                             # back from the calibration assistant: leave
        if self.step == 0:
            self.shot("menu")
            self.step = 1
        if self.step == 1:
            if scene.editor is None:
                self.choose(scene.menu, self.plan[0]) if self.plan else self.step_to(3)
            else:
                self.app.controls.inject("right")
                self.step, self.frames = 2, 0
        elif self.step == 2 and self.frames >= self.dwell:
            self.shot("editor")
            self.app.controls.inject("back")      # cancel: autoplay does not change the therapist's settings
            self.step = 3
        elif self.step == 3 and scene.editor is None:
            if scene.baselines is None:
                self.choose(scene.menu, "baselines")
            else:
                self.step, self.frames = 4, 0
        elif self.step == 4 and self.frames >= self.dwell:
            self.app.controls.inject("select")          # measure the first parameter: walking speed
            self.step = 5
        elif self.step == 5 and scene.measuring is not None:
            from game.measurement import DEMO_S, MEASURE_S
            if abs(scene.measure_s - DEMO_S / 2) < 0.02:
                self.shot("demonstration")
            if scene.measure_s > DEMO_S + MEASURE_S + 0.2:
                self.shot("measured")
                # Keep it as the baseline; with no signal (another rig) there is nothing to keep.
                self.app.controls.inject("select" if scene.measuring.result() is not None else "back")
                self.step, self.frames = 6, 0
        elif self.step == 6 and self.frames >= self.dwell:
            self.shot("baselines")
            self.app.controls.inject("back")
            self.step = 7
        elif self.step == 7:
            if self._markerless() and not self._tracking_seen and not self.visits.get("calibration"):
                if scene.tracking is None:
                    self.choose(scene.menu, "tracking")
                    self.frames = 0
                elif self.frames >= self.dwell:
                    self.shot("tracking")
                    self.app.controls.inject("back")
                    self._tracking_seen = True
                return
            self.choose(scene.menu, "calibration" if not self.visits.get("calibration") else "back")

    def _on_calibration(self, scene) -> None:
        session = scene.session
        if session.calibrating:
            session.wait()          # a trial's calibration runs in a thread: wait for it outside game time
        if self.step == 0 and self.frames == self.dwell and not session.trials:
            self.shot("intro")
            self.app.controls.inject("select")            # the T-pose is held: start the first trial
        elif session.recording is not None and session.recording.number == 1 and self.step == 0 \
                and session.elapsed_s > session.trial_s / 2:
            self.shot("recording")
            self.step = 1
        elif self.step == 1 and session.finished:
            session.wait_for_replays()          # as the calibrations: tracking the skeletons costs no game time
            self.step, self.frames = 4, 0       # the last result and its skeleton are painted on the next frame
        elif self.step == 4 and self.frames >= 2:
            self.shot("results")
            self.app.controls.inject("select" if session.best() is not None else "back")
            self.step, self.frames = 2, 0
        elif self.step == 2 and self.frames >= self.dwell:
            self.shot("accepted")
            self.app.controls.inject("back")
            self.step = 3

    def step_to(self, step: int) -> None:
        self.step = step
