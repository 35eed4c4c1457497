"""The game's side of haptic feedback: mini-games' requests and the tracked body in, tactor commands out.

The host builds the rig's haptic output (`haptics.output.HapticOutput` from the rig file's ``outputs:``) and hands
it to the app, which keeps one `HapticsService` for the session. Each mini-game gets a `GameHaptics` behind its
``services.haptics`` (`game.minigame_api.HapticsApi`); the service turns requests into the feedback modes of
`haptics.modes` with

- the body as the avatar stands in the game's world (its joints posed from ``mocap.pose`` or ``pose``): segment
  frames and positions for contacts and guidance;
- the patient's settings (`profiles.profile.HAPTICS_DEFAULTS`): feedback on or off, per game, each mode's
  strength, the guided degrees of freedom per limb, the speed calibration factor (6.9.3.4), the tactor layout.

Every frame the app calls `frame`: it beats the output's heartbeat (so the output thread turns every motor off
when the frame loop stalls), refreshes the guidance, and turns every motor off when feedback must stop: the game
is paused or ended, a sensor it needs is lost, the scene changes, the therapist pressed the key (F9, the action
``haptics_off``; F9 again turns feedback back on), or the game quits. Nothing here waits for a device:
`HapticOutput.submit` only queues.

Every command the output actually sends comes back through ``on_command`` (from the output's thread) and is
written to the session's ``haptics.csv`` (`game.session_data.SessionData.haptic`).

::

    service = HapticsService(output, profile, record=session_data.haptic, event=session.event,
                             session_start_s=0.0, clock=clock)
    service.start()
    api = HapticsApi(); api.bind(service.for_game("lantern_lift"))
    api.cue("success")
    service.frame(clock(), scene)        # every frame
    service.close()                      # every motor off, the output closed
"""
from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from haptics.commands import TactorCommand
from haptics.layout import LayoutError, TactorLayout, bone_axis, default_layout
from haptics.modes.augmentation import contact_commands
from haptics.modes.saltation import DIRECTIONS, saltation_commands

log = logging.getLogger(__name__)

GUIDANCE_EVERY_S = 0.1        # guidance is refreshed this often (wall clock): pulses of GUIDANCE_PULSE_MS overlap
GUIDANCE_PULSE_MS = 150.0
GUIDANCE_DEAD_ZONE = {"position": 0.04, "rotation": math.radians(6.0)}   # m, rad: "there" within this
CONTACT_PULSE_MS = 120.0
CONTACT_REPEAT_S = 0.25       # the same segment touched again within this is one contact, not a buzz per frame
CONTACT_RENEW_S = 0.1         # a resting collision contact is renewed this often (per object and segment) ...
CONTACT_HELD_MS = 130.0       # ... with pulses this long, so it is felt as long as it lasts, with no gap
SALTATION_PULSE_MS = 40.0     # t_pulse of a game's strokes (20-200 ms, 6.5.2.7)
DEFAULT_ARM_LENGTH_M = 0.6
DEVICE_CHECK_S = 0.5
#: the lab's axes (x forward, y left, z up; the segment frames of `haptics.layout`) in the game's (x right,
#: y forward, z up): a vector in lab axes times this is the same vector in game axes
LAB_TO_GAME = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
#: avatar segment names of the default skeleton that the layouts (mocap names) call otherwise
SEGMENT_ALIASES = {"torso": "upper_torso", "pelvis": "lower_torso", "shin_l": "shank_l", "shin_r": "shank_r"}

#: cue -> (tactors of the sleeve, pulses, pulse ms, gap ms, share of the cue strength): short, distinct patterns
CUES: dict[str, tuple[tuple[int, ...], int, float, float, float]] = {
    "range_reached": ((4, 5, 6, 7), 2, 90.0, 70.0, 1.0),      # a double buzz around the elbow: "there"
    "success": ((0, 4, 8), 3, 60.0, 60.0, 0.9),               # a quick triple along the arm
    "relax": ((0, 1, 2, 3), 2, 300.0, 400.0, 0.5),            # two long soft pulses on the upper arm: "let go"
    "miss": ((8, 9, 10, 11), 1, 250.0, 0.0, 0.6),             # one long buzz at the wrist
    "warning": ((0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11), 1, 200.0, 0.0, 1.0),
}


@dataclass
class Guided:
    segment: str
    position_m: tuple[float, float, float] | None
    rotation: np.ndarray | None


class HapticsService:
    """One per session: the haptic output, the patient's settings, the gates that turn feedback off.

    ``output`` may be None (a rig with no haptic device): then every call does nothing. ``record(time_s, device,
    tactor, intensity, duration_ms, mode)`` gets every command sent (``time_s`` since the session started);
    ``event(kind, **fields)`` gets ``haptics_off``, ``haptics_on``, ``haptics_device_lost`` / ``_back``;
    ``notify(text)`` shows a notice."""

    def __init__(self, output: Any, profile: Any, record: Callable[..., None] | None = None,
                 event: Callable[..., None] | None = None, notify: Callable[[str], None] | None = None,
                 session_start_s: float = 0.0, clock: Callable[[], float] = time.monotonic,
                 wall: Callable[[], float] = time.monotonic) -> None:
        self.output = output
        self.profile = profile
        self._record = record
        self._event = event or (lambda kind, **fields: None)
        self._notify = notify or (lambda text: None)
        # Pulses start on the output's clock (its thread's monotonic clock, or a test's stepped one).
        self._clock, self._wall = clock, getattr(output, "clock", None) or wall
        self._session_start_s = session_start_s
        self.layout = self._layout()
        self.therapist_off = False       # F9: every motor off until F9 again
        self.blocked: str | None = "no game"   # why feedback is held off now (None: it may play)
        self.game: str | None = None
        self.avatar: Any = None          # the avatar of the scene playing, for the body's pose
        self.world: Any = None           # the node its positions are in (the game's world)
        self._guided: dict[str, Guided] = {}
        self._last_guidance_s = -math.inf
        self._last_contact_s: dict[str, float] = {}
        self.contacts: Any = None        # the body against the game's touchable objects (`game.haptics_contacts`)
        self._device_check_s = 0.0
        self._lost: set[str] = set()
        self._rest: dict[tuple[str, str], tuple[Any, np.ndarray]] = {}    # (joint, segment) -> (joint node, rest)
        self.errors = 0
        self.hud: Any = None             # the tactors' HUD of the mini-game playing
        if output is not None:
            output.on_command = self._sent

    # --- settings ------------------------------------------------------------------------------------------------
    @property
    def settings(self) -> dict[str, Any]:
        return self.profile.haptics

    @property
    def available(self) -> bool:
        """There is a haptic device (whether or not feedback is on for this patient)."""
        return self.output is not None

    @property
    def enabled(self) -> bool:
        """Feedback may play now: a device, feedback on for the patient, not stopped by the therapist or a gate."""
        return self.output is not None and bool(self.settings.get("enabled", True)) and not self.therapist_off \
            and self.blocked is None

    def strength(self, mode: str) -> float:
        return float(self.settings.get("strength", {}).get(mode, 0.7))

    @property
    def calibration_factor(self) -> float:
        return float(self.settings.get("calibration_factor", 1.0))

    @property
    def arm_length_m(self) -> float:
        """Eq. 6.1's arm length: the therapist's value, else from the avatar (upper arm + forearm), else 0.6 m."""
        stored = self.settings.get("arm_length_m")
        if stored:
            return float(stored)
        avatar = self.avatar
        if avatar is not None:
            try:
                upper = avatar.joint("forearm_r").getPos(avatar.joint("upper_arm_r")).length()
                lower = avatar.joint("hand_r").getPos(avatar.joint("forearm_r")).length()
                if 0.3 < upper + lower < 1.2:
                    return float(upper + lower)
            except (KeyError, AttributeError):
                pass
        return DEFAULT_ARM_LENGTH_M

    def _layout(self) -> TactorLayout:
        devices = list(getattr(self.output, "devices", []) or [])
        stored = self.settings.get("layout")
        if stored:
            try:
                layout = TactorLayout.from_dict(stored, f"profile of {self.profile.patient}")
                names = {d.name for d in devices}
                if not devices or all(p.device in names for p in layout.placements):
                    return layout
                log.warning("the stored tactor layout names devices this rig does not have (%s); using the "
                            "default layout", sorted({p.device for p in layout.placements} - names))
            except LayoutError as exc:
                log.warning("%s; using the default layout", exc)
                self._notify(f"Haptics: the stored tactor layout is not usable ({exc}); using the default")
        return default_layout(devices)

    def set_layout(self, layout: TactorLayout) -> None:
        """The therapist's new map (the editor saves it in the profile)."""
        self.layout = layout
        if self.contacts is not None:            # the bones that wear tactors may be others now
            self.contacts.rebuild(self._body_segments())

    def sleeve(self) -> str | None:
        """The device that wears the sleeve's numbering (the first with tactors on an arm), for strokes and cues."""
        for placement in self.layout.placements:
            if placement.segment.startswith(("upper_arm", "forearm")):
                return placement.device
        devices = getattr(self.output, "devices", None) or []
        return devices[0].name if devices else None

    # --- the session's life --------------------------------------------------------------------------------------
    def start(self) -> None:
        if self.output is not None:
            self.output.start()

    def close(self) -> None:
        if self.output is not None:
            self.all_off("exit")
            self.output.close()

    def all_off(self, reason: str) -> None:
        """Every motor off now, and the guidance forgotten; logged with ``reason``."""
        self._guided.clear()
        if self.output is not None:
            self.output.all_off(reason)
            self._event("haptics_off", reason=reason)

    def toggle_therapist_off(self) -> bool:
        """The therapist's key: every motor off and feedback held off, or (pressed again) on again. True: off."""
        self.therapist_off = not self.therapist_off
        if self.therapist_off:
            self.all_off("therapist's key")
            self._notify("Haptic feedback off: every motor stopped (F9 turns it on again)")
        else:
            self._event("haptics_on", reason="therapist's key")
            self._notify("Haptic feedback on again")
        return self.therapist_off

    def enter_game(self, game: str, avatar: Any, world: Any) -> GameHaptics:
        """A mini-game starts: its feedback (on if the patient's settings allow it for ``game``)."""
        self.game, self.avatar, self.world = game, avatar, world
        self._guided.clear()
        self._close_contacts()
        self.blocked = None
        return GameHaptics(self, game)

    def leave_scene(self) -> None:
        """Any scene ends: every motor off (only if something could be on)."""
        was_game = self.game is not None
        self._close_contacts()
        self.game = self.avatar = self.world = None
        self.blocked = "no game"
        if was_game:
            self.all_off("scene end")

    def scene_entered(self, scene: Any) -> None:
        """The app's hook after a scene entered: a mini-game's scene (one with ``game_services``) gets its
        feedback connected and the HUD of the tactors in its corner (`game.haptics_hud`)."""
        self.hud = None
        services = getattr(scene, "game_services", None)
        game_id = getattr(scene, "game_id", None)
        if services is None or game_id is None or not hasattr(services, "haptics"):
            return
        if not services.haptics.bound:       # the mini-game scene binds it before the game's start()
            services.haptics.bind(self.enter_game(game_id, getattr(scene, "avatar", None),
                                                  getattr(scene, "world", None)))
        if self.output is not None and getattr(scene, "hud", None) is not None:
            from game.haptics_hud import HapticsHud
            game = getattr(scene, "game", None)
            where = getattr(game, "haptics_hud_pos", None) or HapticsHud.DEFAULT_POS
            self.hud = HapticsHud(scene.hud.root, self.layout, where, on=self.profile.haptics_on(game_id),
                                  aspect=getattr(scene.hud, "aspect", None))

    def scene_left(self) -> None:
        """The app's hook before a scene exits."""
        self.hud = None               # drawn under the scene's HUD, which the scene clears
        self.leave_scene()

    def for_game(self, game: str) -> GameHaptics:
        return GameHaptics(self, game)

    # --- per frame -----------------------------------------------------------------------------------------------
    def frame(self, dt_s: float, scene: Any = None) -> None:
        """Every frame: the heartbeat, the gates of the scene playing, the guidance, lost devices."""
        output = self.output
        if output is None:
            return
        output.heartbeat(self._wall())
        if self.game is not None:
            self._gate(_why_blocked(scene))
        if self._guided and self.enabled:
            now = self._wall()
            if now - self._last_guidance_s >= GUIDANCE_EVERY_S:
                self._last_guidance_s = now
                self._guidance()
        active = self.enabled and self.profile.haptics_on(self.game or "")
        if self.contacts is not None and active:
            self._feel_contacts()
        if self.hud is not None:
            self.hud.update(dt_s, self._levels(), active=active)
        self._device_check_s += dt_s
        if self._device_check_s >= DEVICE_CHECK_S:
            self._device_check_s = 0.0
            self._check_devices()

    def _gate(self, why: str | None) -> None:
        if why == self.blocked:
            return
        previous, self.blocked = self.blocked, why
        if why is not None and previous is None:
            self.all_off(why)

    def _check_devices(self) -> None:
        try:
            lost = {str(name) for name in (self.output.stats().get("lost") or [])}
        except Exception:       # a device's own error must not stop the game
            return
        for name in sorted(lost - self._lost):
            self._notify(f"Haptic device {name} lost; retrying")
            self._event("haptics_device_lost", device=name)
        for name in sorted(self._lost - lost):
            self._notify(f"Haptic device {name} is back")
            self._event("haptics_device_back", device=name)
        self._lost = lost

    # --- requests ------------------------------------------------------------------------------------------------
    def submit(self, commands: list[TactorCommand]) -> None:
        if commands and self.output is not None:
            self.output.submit(commands)

    def contact(self, segment: str, point_m: Sequence[float], normal: Sequence[float], intensity: float) -> None:
        now = self._wall()
        if now - self._last_contact_s.get(segment, -math.inf) < CONTACT_REPEAT_S:
            return
        self._last_contact_s[segment] = now
        segment = self._layout_segment(segment)
        frame = self.segment_frame(segment)
        if frame is None:
            return
        # The world point and normal are brought into the segment's frame (lab axes) by its pose.
        self.submit(contact_commands(self.layout, point_m, normal, intensity=float(intensity), segment=segment,
                                     strength=self.strength("augmentation"), pose=frame,
                                     duration_ms=CONTACT_PULSE_MS))

    # --- contacts by collision (`game.haptics_contacts`) ----------------------------------------------------------
    def touchable(self, node: Any, intensity: float = 1.0, name: str = "") -> None:
        """A game's object the body feels when it touches it (Panda3D collision with the avatar's bones that wear
        tactors). Nothing is added on a rig without a haptic device."""
        if self.output is None or self.avatar is None or self.world is None:
            return
        if self.contacts is None:
            from game.haptics_contacts import BodyContacts
            self.contacts = BodyContacts(self.world, self.avatar, self._body_segments(), renew_s=CONTACT_RENEW_S)
        self.contacts.touchable(node, intensity, name)

    def _body_segments(self) -> list[str]:
        """The avatar's names of the segments that wear tactors in the layout."""
        names = set(self.avatar.names()) if self.avatar is not None else set()
        out = []
        for segment in self.layout.segments():
            game = _game_name(segment)
            out.append(game if game in names else segment)
        return out

    def _feel_contacts(self) -> None:
        commands: list[TactorCommand] = []
        for contact in self.contacts.step(self._wall()):
            segment = self._layout_segment(contact.segment)
            frame = self.segment_frame(segment)
            if frame is None:
                continue
            # World point and normal, brought into the segment's frame (lab axes, T-pose) by its pose.
            commands += contact_commands(self.layout, contact.point_m, contact.normal, intensity=contact.intensity,
                                         segment=segment, strength=self.strength("augmentation"), pose=frame,
                                         duration_ms=CONTACT_HELD_MS)
        self.submit(commands)

    def _close_contacts(self) -> None:
        if self.contacts is not None:
            self.contacts.close()
            self.contacts = None

    def guide(self, segment: str, target_position_m: Sequence[float] | None, target_rotation: Any) -> None:
        position = None if target_position_m is None else tuple(float(v) for v in target_position_m)
        rotation = None if target_rotation is None else np.asarray(target_rotation, float).reshape(3, 3)
        segment = self._layout_segment(segment)
        self._guided[segment] = Guided(segment, position, rotation)     # type: ignore[arg-type]

    def stop_guiding(self, segment: str | None) -> None:
        if segment is None:
            self._guided.clear()
        else:
            self._guided.pop(self._layout_segment(segment), None)

    def _guidance(self) -> None:
        from haptics.modes.guidance import GuidanceDof, guidance_commands
        dofs_per_limb = self.settings.get("guidance") or {}
        current: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        targets: dict[str, tuple[Any, Any]] = {}
        dofs = []
        for segment, guided in self._guided.items():
            frame = self.segment_frame(segment)
            if frame is None:
                continue
            current[segment] = frame
            targets[segment] = (guided.position_m, guided.rotation)
            # The therapist's degrees of freedom for this limb (Configure > Haptic feedback): each kind on all
            # three axes of the world, two tactors each.
            kinds = dofs_per_limb.get(segment, dofs_per_limb.get(_game_name(segment), ["position"]))
            for kind in kinds:
                if (guided.position_m if kind == "position" else guided.rotation) is None:
                    continue
                for axis in ("x", "y", "z"):
                    dofs.append(GuidanceDof(segment=segment, kind=kind, axis=axis,
                                            dead_zone=GUIDANCE_DEAD_ZONE[kind], strength=1.0))
        if not dofs:
            return
        self.submit(guidance_commands(self.layout, dofs, current, targets, strength=self.strength("guidance"),
                                      duration_ms=GUIDANCE_PULSE_MS))

    def saltation(self, direction: str, speed_m_s: float, intensity: float | None = None,
                  mode_strength: str = "saltation") -> None:
        if direction not in DIRECTIONS:
            raise ValueError(f"unknown saltation direction {direction!r}; known: {', '.join(DIRECTIONS)}")
        device = self.sleeve()
        if device is None:
            return
        level = self.strength(mode_strength) if intensity is None else intensity
        try:
            commands = saltation_commands(device, direction, self.arm_length_m, float(speed_m_s), self._wall(),
                                          intensity=level, t_pulse_ms=SALTATION_PULSE_MS,
                                          calibration_factor=self.calibration_factor)
        except ValueError as exc:       # a speed the arm cannot show with these pulses: say so once, go on
            self._warn(f"saltation {direction} at {speed_m_s:g} m/s: {exc}")
            return
        self.submit(commands)

    def cue(self, name: str) -> None:
        pattern = CUES.get(name)
        device = self.sleeve()
        if pattern is None or device is None:
            return
        tactors, pulses, pulse_ms, gap_ms, share = pattern
        count = self._tactor_count(device)
        level = min(1.0, self.strength("cue") * share)
        start = self._wall()
        commands = [TactorCommand(device, t, level, pulse_ms, "cue", start + k * (pulse_ms + gap_ms) / 1000.0)
                    for k in range(pulses) for t in tactors if t < count]
        self.submit(commands)

    def test_tactor(self, device: str, tactor: int, intensity: float = 0.8, duration_ms: float = 400.0) -> None:
        """The editor's test of one tactor: one pulse, even with feedback off for the patient (not the F9 stop)."""
        if self.output is not None and not self.therapist_off:
            self.submit([TactorCommand(device, int(tactor), intensity, duration_ms, "test")])

    def stroke(self, direction: str, speed_m_s: float) -> bool:
        """The editor's calibration stroke (6.9.3.4), whatever the games' switches say; False if it cannot play."""
        if self.output is None or self.therapist_off:
            return False
        self.saltation(direction, speed_m_s, intensity=max(0.5, self.strength("saltation")))
        return True

    def _warn(self, text: str) -> None:
        self.errors += 1
        if self.errors <= 5:
            log.warning("haptics: %s", text)

    def _tactor_count(self, device: str) -> int:
        for d in getattr(self.output, "devices", []) or []:
            if d.name == device:
                return int(d.tactor_count)
        return 12

    # --- the body ------------------------------------------------------------------------------------------------
    def _layout_segment(self, segment: str) -> str:
        """The layout's name for an avatar segment (the default skeleton's ``torso`` is ``upper_torso``)."""
        return SEGMENT_ALIASES.get(segment, segment)

    def segment_frame(self, segment: str) -> tuple[np.ndarray, np.ndarray] | None:
        """``(origin_m, rotation)`` of the layout's ``segment`` in the game's world: the rotation takes a vector in
        the segment's frame (lab axes, T-pose, as `haptics.layout` places tactors) into world axes."""
        avatar, world = self.avatar, self.world
        if avatar is None or world is None:
            return None
        names = avatar.names()
        game_name = _game_name(segment)
        name = game_name if game_name in names else segment
        if name not in names:
            return None
        joint = avatar.joint(name)
        mat = joint.getMat(world)
        m = np.array([[mat.getCell(r, c) for c in range(4)] for r in range(4)])
        joint_to_world = m[:3, :3].T                          # Panda3D's rows are the axes: transpose for columns
        # The bone's rest rotation is fixed while the joint is: found once per joint, not searched for per frame
        # (a rebuilt body has other joint nodes, which are looked at afresh).
        cached = self._rest.get((name, segment))
        if cached is None or cached[0] != joint:
            cached = self._rest[(name, segment)] = (joint, _rest_rotation(joint, name, segment))
        return m[3, :3].copy(), joint_to_world @ cached[1] @ LAB_TO_GAME

    def tactor_world_position(self, device: str, tactor: int) -> np.ndarray | None:
        placement = self.layout.find(device, tactor)
        if placement is None:
            return None
        frame = self.segment_frame(placement.segment)
        if frame is None:
            return None
        origin, rotation = frame
        return origin + rotation @ np.asarray(placement.position, float)

    # --- what is on now (the HUD, the editor's plot) ---------------------------------------------------------------
    def state(self) -> dict[str, list[float]]:
        if self.output is None:
            return {}
        try:
            return {str(k): [float(v) for v in values] for k, values in self.output.state().items()}
        except Exception:
            return {}

    def _levels(self) -> Mapping[str, Sequence[float]]:
        """The output's levels as it hands them out (already a copy), for the HUD every frame: not converted again
        into new lists as `state` does for the editor."""
        try:
            return self.output.state()
        except Exception:
            return {}

    def _sent(self, time_s: float, device: str, tactor: int, intensity: float, duration_ms: float,
              mode: str) -> None:
        """From the output's thread, for every command sent: into haptics.csv, at the game's time when it was sent
        (seconds since the session started, as the events and signals.csv count it; on a live run that is the
        monotonic clock the output sends on, on a stepped run the frame the game had reached)."""
        if self._record is not None:
            self._record(self._clock() - self._session_start_s, device, tactor, intensity, duration_ms, mode)


class GameHaptics:
    """What a mini-game's `HapticsApi` calls: the service, for one game, on only if the patient's switch for the
    game is on. Errors in the feedback never reach the game (logged, counted)."""

    def __init__(self, service: HapticsService, game: str) -> None:
        self.service, self.game = service, game

    @property
    def enabled(self) -> bool:
        return self.service.enabled and self.service.game == self.game and self.service.profile.haptics_on(self.game)

    @property
    def directions(self) -> tuple[str, ...]:
        return tuple(DIRECTIONS)

    def _safely(self, what: str, call: Callable[[], None]) -> None:
        try:
            call()
        except Exception as exc:          # a mode's or a device's failure never stops the game
            self.service._warn(f"{what} failed: {exc.__class__.__name__}: {exc}")

    def touchable(self, node: Any, intensity: float = 1.0, name: str = "") -> None:
        # registered even while feedback is held off (paused, F9): it is felt once feedback is on again
        if self.service.game == self.game:
            self._safely("touchable", lambda: self.service.touchable(node, intensity, name))

    def contact(self, segment: str, point_m: Sequence[float], normal: Sequence[float], intensity: float) -> None:
        if self.enabled:
            self._safely("contact", lambda: self.service.contact(segment, point_m, normal, intensity))

    def guide(self, segment: str, target_position_m: Sequence[float] | None = None, target_rotation: Any = None
              ) -> None:
        if self.enabled:
            self._safely("guide", lambda: self.service.guide(segment, target_position_m, target_rotation))

    def stop_guiding(self, segment: str | None = None) -> None:
        self._safely("stop_guiding", lambda: self.service.stop_guiding(segment))

    def saltation(self, direction: str, speed_m_s: float) -> None:
        if direction not in DIRECTIONS:          # a typo in the game shows at once
            raise ValueError(f"unknown saltation direction {direction!r}; known: {', '.join(DIRECTIONS)}")
        if self.enabled:
            self._safely("saltation", lambda: self.service.saltation(direction, speed_m_s))

    def cue(self, name: str) -> None:
        if self.enabled:
            self._safely("cue", lambda: self.service.cue(name))


def _why_blocked(scene: Any) -> str | None:
    """Why the scene playing holds feedback off now (paused, ended, a sensor it needs lost), or None."""
    if scene is None:
        return "no game"
    if getattr(scene, "ended", False):
        return "game ended"
    game = getattr(scene, "game", None)
    if game is not None and getattr(game, "finished", False):
        return "game finished"
    services = getattr(scene, "services", None)
    signals = getattr(game, "signals", ()) if game is not None else ()
    bus = getattr(services, "bus", None)
    if bus is not None and signals and bus.lost(signals):
        return "sensor lost"
    if getattr(scene, "paused", False):
        return "paused"
    return None


def _game_name(segment: str) -> str:
    """The default skeleton's name for a layout (mocap) segment."""
    for game, layout in SEGMENT_ALIASES.items():
        if layout == segment:
            return game
    return segment


def _rest_rotation(joint: Any, avatar_name: str, layout_segment: str) -> np.ndarray:
    """The rotation from the T-pose the layout assumes to the way this avatar draws the bone at rest: the identity
    for a calibrated (mocap) skeleton, a quarter turn for the default skeleton's hanging arms."""
    holder = joint.find(f"bone-{avatar_name}")
    if holder.isEmpty():
        return np.eye(3)
    q = holder.getQuat(joint)
    drawn = q.xform(_vec3(0.0, 1.0, 0.0))           # the holder's +y runs along the bone
    drawn_v = np.array([drawn.x, drawn.y, drawn.z])
    expected = LAB_TO_GAME @ np.asarray(bone_axis(layout_segment), float)
    return _rotation_between(expected, drawn_v)


def _vec3(x: float, y: float, z: float) -> Any:
    from panda3d.core import Vec3
    return Vec3(x, y, z)


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction ``a`` to direction ``b`` (Rodrigues).

    >>> np.round(_rotation_between(np.array([1.0, 0, 0]), np.array([0, 0, -1.0])) @ [1, 0, 0], 6) + 0.0
    array([ 0.,  0., -1.])
    """
    a = a / (np.linalg.norm(a) or 1.0)
    b = b / (np.linalg.norm(b) or 1.0)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if np.linalg.norm(v) < 1e-9:
        if c > 0:
            return np.eye(3)
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k * (1 / (1 + c))


def settings_summary(settings: Mapping[str, Any]) -> str:
    """One line for the log: ``on, strengths aug 0.8 gui 0.6 sal 0.7 cue 0.7, factor 1``."""
    strengths = " ".join(f"{k[:3]} {v:g}" for k, v in settings.get("strength", {}).items())
    return (f"{'on' if settings.get('enabled', True) else 'off'}, strengths {strengths}, "
            f"factor {settings.get('calibration_factor', 1.0):g}")
