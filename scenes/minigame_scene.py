"""The mini-game host: builds a game's world and services, runs its hooks, pauses on a lost sensor.

Esc ends the game at any moment (player or therapist); P pauses. When a game ends, finished or not,
what it collected is granted (collected artifacts are never lost) and the flow moves to Results.

A signal the rig cannot measure (a markerless rig's ``markerless.measures``, `game.markerless_measures`) is not a
lost sensor: the game is told (``services.unmeasured``); one it cannot do without (not in its ``optional_signals``)
stops its clock with the rig's reason on screen, and the end screen says which measures were not measured.
"""
from __future__ import annotations

import logging
import traceback
from datetime import datetime, timezone

from assets import shapes
from game.avatar import Avatar
from game.body_status import body_status
from game.markerless_measures import notice_line, unmeasured
from game.minigame_api import KeyReader, MiniGameResult, MiniGameServices, MovementLog, RewardCollector
from game.parameters import resolve
from input_plugins.catalogue import signal_label
from profiles.parameters import PARAMETERS
from scenes.base import Scene

log = logging.getLogger(__name__)
CELEBRATE_S = 1.5     # the finished game stays on screen this long before the results
STATUS_TEXT = 0.1     # the middle panel's message (sensor lost, paused): read from across the room
STATUS_WIDTH = 2.6    # its lines wrap at this width (aspect2d units: inside a 16:10 screen's 3.2)
STATUS_MARGIN = 0.05
STATUS_BIN_ORDER = 40  # in the gui-popup bin, under the notices (50)


class MiniGameScene(Scene):
    name = "minigame"

    def setup(self, game: str, **_):
        services = self.services
        self.game_id = game
        self.label = f"minigame_{game}"
        self.entry = services.minigames[game]
        self.game = self.entry.cls()
        self.paused = False
        self.finished_for_s = 0.0
        self.ended = False
        self.active_s = 0.0
        self.lost_s = 0.0
        params, notices = resolve(self.entry.cls.parameters, services.settings.get(game), services.profile.values())
        for notice in notices:
            services.notices.post(notice)
            services.session.event("notice", text=notice, game=game)
        self.add_lights()
        self.avatar = Avatar(self.world, services.skeleton)
        collector = RewardCollector(services.rules.artifacts, services.inventory.counts, services.rules.set_size,
                                    on_collect=self._collected)
        movements = MovementLog(sink=lambda kind, **fields: services.record_movement(game, kind, fields))
        self.game_services = MiniGameServices(
            bus=services.bus_reader, hud=self.hud, audio=services.audio, avatar=self.avatar, rewards=collector,
            log=movements, params=params, world=self.world, camera=services.camera, shapes=shapes,
            notify=services.notices.post, keys=KeyReader(services.controls),
            previous=dict(services.results.get(game, {})), unmeasured={})
        self.unmeasured_ever: dict[str, str] = {}      # every signal the rig could not measure during this game
        self.unmeasured_s: dict[str, float] = {}       # ... and for how long (game seconds)
        self.scene_s = 0.0                             # game seconds since the game's scene opened
        self._refresh_unmeasured()
        if services.haptics is not None:
            # Connected before start(), so a game may ask for feedback from its first line.
            self.game_services.haptics.bind(services.haptics.enter_game(game, self.avatar, self.world))
        services.session.event("minigame_start", game=game, params=params)
        services.audio.ambience(None)
        self._start_error = None
        try:
            self.game.start(self.game_services)
        except Exception as exc:
            # Not ended here: the flow is still entering this state and would refuse the move to Results.
            self._start_error = exc
            return
        # Under the title, right: clear of the games' side panels and their bottom lines.
        self.body_line = self.hud.text("", (services.aspect - 0.08, 0.9), align="right", scale=0.066,
                                       fg=(1, 0.6, 0.6, 1))
        self.status = self.hud.text("", (0, 0.1), scale=STATUS_TEXT, fg=(1, 0.85, 0.2, 1),
                                    wordwrap=STATUS_WIDTH / STATUS_TEXT)
        self.status_panel = self.hud.panel(-STATUS_WIDTH / 2, STATUS_WIDTH / 2, -0.05, 0.28, colour=(0, 0, 0, 0.8))
        self.status_panel.hide()
        self.status.reparentTo(self.status_panel)
        # Over everything the game and its services put up later (the haptics figure covered its words).
        self.status_panel.setBin("gui-popup", STATUS_BIN_ORDER)
        self.unmeasured_panel = self.hud.panel(-1.35, 1.35, -0.34, 0.32, colour=(0, 0, 0, 0.85))
        self.unmeasured_text = self.hud.text("", (0, 0.2), scale=0.075, fg=(1, 0.85, 0.2, 1), wordwrap=2.5 / 0.075,
                                             parent=self.unmeasured_panel)
        self.unmeasured_panel.hide()

    def _collected(self, kind: str, count: int, reason: str) -> None:
        self.services.audio.play("collect")
        self.services.session.event("artifact", game=self.game_id, type=kind, count=count, reason=reason)

    def _broken(self, hook: str, exc: Exception) -> None:
        where = traceback.extract_tb(exc.__traceback__)[-1]
        text = (f"Mini-game {self.entry.cls.name} stopped: {exc.__class__.__name__} in {hook}() at "
                f"{where.filename}:{where.lineno}")
        log.error(text)
        self.services.notices.post(text)
        self.services.session.event("minigame_error", game=self.game_id, error=text)
        self.end(aborted=True, error=text)

    def _refresh_unmeasured(self) -> dict[str, str]:
        """Bring ``services.unmeasured`` up to date; the unmeasured signals the game cannot play without (all of
        them when it reads nothing the rig measures)."""
        now = unmeasured(self.services.bus.value, self.game.signals)
        held = self.game_services.unmeasured
        if now != held:
            held.clear()
            held.update(now)
            self.services.session.event("unmeasured", game=self.game_id, signals=dict(now))
        self.unmeasured_ever.update(now)
        if not now:
            return {}
        if all(signal in now for signal in self.game.signals):
            return dict(now)
        optional = set(getattr(self.game, "optional_signals", ()))
        return {signal: reason for signal, reason in now.items() if signal not in optional}

    def _show_unmeasured(self, missing: dict[str, str]) -> None:
        if not missing:
            self.unmeasured_panel.hide()
            return
        what = notice_line(missing).removeprefix("Not measured by this rig: ")
        self.unmeasured_text.setText(f"This rig cannot measure what {self.entry.cls.name} needs:\n"
                                     f"{what[:1].upper()}{what[1:]}.\nThe game waits; Esc ends it.")
        rows = max(1, self.unmeasured_text.textNode.getNumRows())
        self.unmeasured_panel["frameSize"] = (-1.35, 1.35, 0.2 - rows * 0.079 - 0.01, 0.32)   # fits the lines
        self.unmeasured_panel.show()

    def _show_status(self, text: str) -> None:
        """``text`` on the dark panel in the middle (wrapped; the panel grows to hold it), or no panel when empty."""
        if text == self.status.getText():
            return
        self.status.setText(text)
        bounds = self.status.getTightBounds(self.status_panel) if text else None
        if bounds is None:
            self.status_panel.hide()
            return
        low, high = bounds
        self.status_panel["frameSize"] = (-STATUS_WIDTH / 2 - STATUS_MARGIN, STATUS_WIDTH / 2 + STATUS_MARGIN,
                                          low.z - STATUS_MARGIN, high.z + STATUS_MARGIN)
        self.status_panel.show()

    def update(self, dt_s):
        super().update(dt_s)
        if self._start_error is not None and not self.ended:
            self._broken("start", self._start_error)
        if self.ended:
            return
        services, controls = self.services, self.services.controls
        if controls.consume("back"):
            self.end(aborted=True)
            return
        if controls.consume("pause"):
            self.paused = not self.paused
        missing = self._refresh_unmeasured()
        self._show_unmeasured(missing)
        self.scene_s += dt_s
        for signal in self.game_services.unmeasured:
            self.unmeasured_s[signal] = self.unmeasured_s.get(signal, 0.0) + dt_s
        if missing:
            self.lost_s += dt_s
            self._show_status("")
            return                                # nothing to play with: the game's clock stops, no numbers made
        lost = services.bus.lost([s for s in self.game.signals if s not in self.game_services.unmeasured])
        if lost:
            self.lost_s += dt_s
            self._show_status("Sensor lost: " + ", ".join(signal_label(s) for s in lost) +
                              "\nwaiting for it to return")
            return                                # the game's clock stops until the signal returns
        if self.paused:
            self._show_status("Paused: press P to go on")
            return
        self._show_status("")
        # Heart rate and electrode quality come once a second: older than three seconds is lost.
        self.body_line.setText(body_status(services.bus.value, lambda name: services.bus.fresh(name, 3.0)))
        self.avatar.follow(services.bus)
        if self.game.finished:
            self.finished_for_s += dt_s
            if self.finished_for_s >= CELEBRATE_S:
                self.end(aborted=False)
            return
        self.active_s += dt_s
        try:
            self.game.update(dt_s)
        except Exception as exc:
            self._broken("update", exc)
            return
        if self.game.finished:
            services.audio.play("end")

    def _update_baselines(self, measures: dict) -> dict:
        """A performance beyond the baseline (by more than its threshold) becomes the new baseline.

        Returns ``{measure: the old baseline}`` for each one raised: the results screen marks them itself
        (a notice would be cleared by the scene change before anyone read it).
        """
        services = self.services
        raised = {}
        for measure, parameter in self.entry.cls.baseline_measures.items():
            value = measures.get(measure)
            old = services.profile.baselines.get(parameter)
            if isinstance(value, (int, float)) and services.profile.update_baseline(
                    parameter, value, why=f"{self.entry.cls.name}: {measure} {value:g}"):
                raised[measure] = old
                services.session.event("baseline_update", parameter=parameter, value=value, game=self.game_id,
                                       label=_readable(parameter, value))
        return raised

    def end(self, aborted: bool, error: str | None = None) -> None:
        if self.ended:
            return
        self.ended = True
        services = self.services
        try:
            result = self.game.stop(aborted=aborted)
        except Exception as exc:   # a game whose stop() fails still keeps what was collected
            log.error("stop() of %s failed: %s", self.game_id, exc)
            result = MiniGameResult(success=False, aborted=True, artifacts=dict(self.game_services.rewards.counts))
        if error:
            result.summary = [error] + list(result.summary)
        # The end screen names what went unmeasured for much of the game: a measure only waiting its first
        # seconds (a markerless head's neutral is taken at the first rest) was measured, and is not named.
        mostly = {signal: reason for signal, reason in self.unmeasured_ever.items()
                  if self.active_s == 0.0 or self.unmeasured_s.get(signal, 0.0) >= 0.5 * self.scene_s}
        if mostly:
            result.summary = [notice_line(mostly)] + list(result.summary)
            if self.active_s == 0.0:
                result.measures = {}          # never played: its zeros would be numbers the rig never measured
        award = services.rules.grant(services.inventory, result.artifacts, source=self.game_id,
                                effort_fraction=result.effort_fraction,
                                when=datetime.now(timezone.utc).isoformat(timespec="seconds"))
        services.save_profile()
        self.previous_measures = dict(services.results.get(self.game_id, {}))
        raised: dict = {}
        if result.measures and not result.aborted:
            services.results[self.game_id] = dict(result.measures)
            raised = self._update_baselines(result.measures)
            services.save_profile()
        if award.bonus_points:
            services.audio.play("bonus")
        if award.new_tablets:
            services.audio.play("tablet")
        services.session.event("minigame_end", game=self.game_id, success=result.success, aborted=result.aborted,
                          active_s=round(self.active_s, 2), sensor_lost_s=round(self.lost_s, 2),
                          measures=result.measures, award=award.as_dict(),
                          **({"unmeasured": dict(self.unmeasured_ever)} if self.unmeasured_ever else {}))
        services.flow.go("Results", game=self.game_id, result=result, award=award, previous=self.previous_measures,
                         new_baselines=raised)


def _readable(parameter: str, value: float) -> str:
    """'cervical_rotation_deg', 150.4 -> 'Neck rotation arc 150 deg': the therapist's label, three figures."""
    known = PARAMETERS.get(parameter)
    label, unit = (known.label, known.unit) if known else (parameter.replace("_", " "), "")
    return f"{label} {value:.3g} {unit}".rstrip()
