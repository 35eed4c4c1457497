"""Three Wind Gods: the pipes on the beach, the three gods, the melody. Built only on the mini-game API.

Haptic feedback (``services.haptics``): the "range_reached" cue the moment a movement reaches its range (as the
pipe sounds), and, when the patient's turn starts and after each note, a stroke along the arm by saltation that
points from the pipe just played to the next one (towards the body for a pipe to the left, away for one to the
right, up the wrist for the same pipe again).

On a rig that cannot measure one of the head's axes (``services.unmeasured``: a markerless camera that sees no ears,
eyes or nose has no neck rotation), that god's pipe stands grey with "not measured" under it, the melodies use the
other pipes, and the end screen gives no arc for it (the host says why).
"""
from __future__ import annotations

import math

from direct.gui.DirectGui import DirectFrame

from game.minigame_api import MiniGame, Parameter

from .rules import AXES, PIPES, Level, MovementDetector, melody

NOTE_S = 1.6                 # one demonstrated note: the god moves, the pipe glows and sounds
PAUSE_AFTER_DEMO_S = 0.8
GOD_COLOURS = {"flexion": (0.95, 0.45, 0.2), "rotation": (0.25, 0.6, 1.0), "lateral": (0.6, 0.9, 0.3)}
GOD_WORDS = {"flexion": "Nod", "rotation": "Turn", "lateral": "Tilt"}
PIPE_X = {"flexion": -3.0, "rotation": 0.0, "lateral": 3.0}
PIPE_HEIGHTS = {"flexion": 2.6, "rotation": 3.4, "lateral": 4.2}
STROKE_SPEED_M_S = 0.3        # the saltation stroke towards the next pipe: slow enough to feel its direction


class ThreeWindGods(MiniGame):
    name = "Three Wind Gods"
    description = ("Listen to the melody of the wind pipes, then play it back with your head: nod, turn or "
                   "tilt like the god of each pipe, from one side all the way to the other.")
    rationale = ("Cervical range of motion in flexion-extension, axial rotation and lateral flexion, with a "
                 "memory task that turns repetition into play; smooth movements earn a bonus.")
    signals = ("head.flexion_deg", "head.rotation_deg", "head.lateral_deg")
    optional_signals = signals        # any one or two of the axes can be played without; not all three
    site = "beach"
    haptics_hud_pos = (-1.47, 0.05)   # the tactors' figure, left of the nodding god's pipe
    # The study's CROM (7.5.1.4): the mean arc from one side to the other, as the profile keeps it (schema 2).
    baseline_measures = {"mean_flexion_arc_deg": "cervical_flexion_deg",
                         "mean_rotation_arc_deg": "cervical_rotation_deg",
                         "mean_lateral_arc_deg": "cervical_lateral_deg"}
    parameters = {
        "levels": Parameter(int, 3, "Levels", range=(1, 10)),
        "start_length": Parameter(int, 2, "Notes in the first melody", range=(1, 6)),
        "flexion_arc_deg": Parameter(float, 95.0, "Nod arc, chin down to looking up", unit="deg",
                                     range=(20.0, 180.0), step=5.0, default_from="goal.cervical_flexion_deg"),
        "rotation_arc_deg": Parameter(float, 130.0, "Turn arc, left to right", unit="deg", range=(20.0, 200.0),
                                      step=5.0, default_from="goal.cervical_rotation_deg"),
        "lateral_arc_deg": Parameter(float, 60.0, "Tilt arc, shoulder to shoulder", unit="deg",
                                     range=(20.0, 140.0), step=5.0, default_from="goal.cervical_lateral_deg"),
        "range_percent": Parameter(int, 95, "Share of the arc required", unit="%", range=(50, 110), step=5,
                                   description="The first study made the game easier by asking a few percent "
                                               "less than the goal range (reference 7.4.2)."),
        "smooth_threshold": Parameter(float, -9.0, "Smoothness for a bonus (log jerk)", range=(-20.0, 0.0),
                                      step=0.5),
        "show_hints": Parameter(bool, True, "Show which god comes next"),
        "seed": Parameter(int, 1, "Melodies", range=(1, 999)),
    }

    def start(self, services):
        super().start(services)
        p = services.params
        self.ranges = {a: p[f"{a}_arc_deg"] * p["range_percent"] / 100.0 for a in AXES}   # arcs, side to side
        self.detector = MovementDetector(self.ranges)
        self.level_number = 0
        self.t_s = 0.0
        self.notes_played = self.smooth = self.mistakes = self.passed_over = 0
        self.arcs_deg: dict[str, list[float]] = {a: [] for a in AXES}   # every crossing of neutral, per axis
        self.angles = {a: 0.0 for a in AXES}
        self.last_pipe: str | None = None      # the pipe the next one's direction is shown from
        self._build_world()
        self._build_hud()
        self._next_level()

    def _build_world(self):
        s, world = self.services.shapes, self.services.world
        s.disc(80, (0.93, 0.86, 0.62)).reparentTo(world)
        sea = s.disc(600, (0.1, 0.45, 0.7))
        sea.reparentTo(world)
        sea.setPos(0, 260, -0.3)
        base = s.box(10, 3, 1.0, (0.72, 0.66, 0.55))
        base.reparentTo(world)
        base.setY(8)
        self.pipes, self.gods = {}, {}
        for axis in AXES:
            x, height = PIPE_X[axis], PIPE_HEIGHTS[axis]
            pipe = s.cylinder(0.7, height, GOD_COLOURS[axis], segments=12)
            pipe.reparentTo(world)
            pipe.setPos(x, 8, 1.0)
            mouth = s.cylinder(0.45, 0.15, (0.05, 0.05, 0.05), segments=12)
            mouth.reparentTo(pipe)
            mouth.setZ(height)
            self.pipes[axis] = pipe
            god = world.attachNewNode(f"god-{axis}")    # a robed figure on the pipe, head on its own joint
            god.setPos(x, 7.4, 1.0 + height)
            robe = tuple(0.55 + 0.45 * c for c in GOD_COLOURS[axis])     # lighter than its pipe: easy to see
            body = s.cylinder(0.45, 1.3, robe, segments=10, radius_top=0.25)
            body.reparentTo(god)
            neck = god.attachNewNode("neck")
            neck.setZ(1.3)
            head = s.sphere(0.42, (0.95, 0.85, 0.7), rings=6, segments=10)
            head.reparentTo(neck)
            head.setZ(0.42)
            nose = s.box(0.12, 0.2, 0.12, (0.8, 0.6, 0.45), centred_z=True)
            nose.reparentTo(head)
            nose.setY(-0.42)                             # the gods face the player
            for side in (-1, 1):
                eye = s.box(0.09, 0.05, 0.09, (0.05, 0.05, 0.1), centred_z=True)
                eye.reparentTo(head)
                eye.setPos(side * 0.15, -0.39, 0.12)
            self.gods[axis] = neck
        self.services.avatar.root.setPos(4.2, 2.0, 0)    # beside the view, so it hides no god
        self.services.avatar.root.setH(25)
        self.services.camera.setPos(0, -6.5, 2.6)
        self.services.camera.lookAt(0, 8, 3.2)

    def _build_hud(self):
        hud = self.services.hud
        hud.title(self.name)
        self.level_text = hud.text("", (-1.35, 0.62), scale=0.08)
        self.words = {}
        for axis in AXES:   # big word under each pipe: which movement each god wants, on a dark card (the blue
            # "Turn" was lost against its own pipe)
            word = hud.text(GOD_WORDS[axis], (PIPE_X[axis] * 0.33, -0.35), scale=0.1, fg=(*GOD_COLOURS[axis], 1))
            word.textNode.setCardColor(0, 0, 0, 0.7)
            word.textNode.setCardAsMargin(0.25, 0.25, 0.12, 0.08)
            word.textNode.setCardDecal(True)
            self.words[axis] = word
        self.unheard: tuple[str, ...] = ()      # the axes the rig cannot measure, as last painted
        hud.panel(-1.2, 1.2, -0.98, -0.5)
        # In the bottom panel (made after it, so drawn over it), between the melody's dots and the range bar: over
        # the sky it crossed the gods' heads.
        self.phase_text = hud.text("", (0, -0.775), scale=0.075, fg=(1, 0.9, 0.3, 1))
        self.dots_root = hud.root.attachNewNode("dots")
        self.dots: list[DirectFrame] = []
        self.scale_label = hud.text("", (-1.1, -0.9), align="left", scale=0.066)
        self.scale_bar = hud.bar((-0.2, -0.92), (1.3, 0.07), vertical=False)
        self.scale_bar.set_marker(0.999)

    def _next_level(self):
        p = self.services.params
        self.level_number += 1
        self.level = Level(self.level_number, self._playable(melody(self.level_number, p["start_length"],
                                                                      p["seed"])))
        self._demonstrate()

    def _unmeasured_axes(self) -> tuple[str, ...]:
        unmeasured = getattr(self.services, "unmeasured", None) or {}
        return tuple(a for a in AXES if f"head.{a}_deg" in unmeasured)

    def _playable(self, notes: list[str]) -> list[str]:
        """The melody with each note the rig cannot hear moved to the pipes it can (in turn, same length)."""
        heard = [a for a in AXES if a not in self._unmeasured_axes()]
        if not heard or len(heard) == len(AXES):
            return notes
        return [n if n in heard else heard[i % len(heard)] for i, n in enumerate(notes)]

    def _paint_unheard(self):
        """Grey the pipes the rig cannot measure, with "not measured" under them; the rest of the melody moves."""
        unheard = self._unmeasured_axes()
        if unheard == self.unheard:
            return
        self.unheard = unheard
        for axis in AXES:
            off = axis in unheard
            self.words[axis].setText(f"{GOD_WORDS[axis]}\nnot measured" if off else GOD_WORDS[axis])
            self.words[axis]["fg"] = (0.6, 0.6, 0.6, 1) if off else (*GOD_COLOURS[axis], 1)
            self.pipes[axis].setColorScale((0.45, 0.45, 0.45, 1) if off else (1, 1, 1, 1))
        rest = self.level.notes[self.level.position:]
        self.level.notes[self.level.position:] = self._playable(rest)
        self._draw_dots()

    def _demonstrate(self):
        self.phase, self.phase_s, self.demo_note = "listen", 0.0, -1
        self.last_pipe = None
        self.phase_text.setText("Listen and watch the gods")
        self._draw_dots()

    def _draw_dots(self):
        # Destroyed, not detached: DirectGUI's registry keeps a detached frame for good (the hour-long soak counted
        # every dot of every melody drawn, dozens a game).
        for dot in self.dots:
            dot.destroy()
        self.dots = []
        notes = self.level.notes
        width = 0.16
        for i, axis in enumerate(notes):
            played = i < self.level.position
            hint = self.services.params["show_hints"] or played
            colour = (*GOD_COLOURS[axis], 1) if hint else (0.6, 0.6, 0.6, 1)
            size = 0.055 if i == self.level.position and self.phase == "play" else 0.04
            dot = DirectFrame(parent=self.dots_root, frameColor=colour if played or self.phase == "listen" or hint
                              else (0.4, 0.4, 0.4, 1), frameSize=(-size, size, -size, size),
                              pos=((i - (len(notes) - 1) / 2) * width, 0, -0.62))
            self.dots.append(dot)
            if not played and self.phase == "play":
                dot.setColorScale(0.55, 0.55, 0.55, 1) if i != self.level.position else None

    # --- frame -----------------------------------------------------------------------------------
    def update(self, dt_s):
        self.t_s += dt_s
        self.phase_s += dt_s
        self._paint_unheard()
        if self.phase == "listen":
            self._update_demo()
        else:
            self._update_play()
        self._paint()

    def _update_demo(self):
        note = int(self.phase_s // NOTE_S)
        for neck in self.gods.values():
            neck.setHpr(0, 0, 0)
        if note < len(self.level.notes):
            axis = self.level.notes[note]
            if note != self.demo_note:
                self.demo_note = note
                self.services.audio.play_at(PIPES[axis], self.pipes[axis])
            swing = 35 * math.sin(math.pi * (self.phase_s % NOTE_S) / (NOTE_S * 0.8)) if \
                (self.phase_s % NOTE_S) < NOTE_S * 0.8 else 0.0
            hpr = {"flexion": (0, -swing, 0), "rotation": (swing, 0, 0), "lateral": (0, 0, swing)}[axis]
            self.gods[axis].setHpr(*hpr)
            for other, pipe in self.pipes.items():
                pipe.setColorScale((1.6, 1.6, 1.6, 1) if other == axis else
                                   (0.45, 0.45, 0.45, 1) if other in self.unheard else (0.75, 0.75, 0.75, 1))
        elif self.phase_s >= len(self.level.notes) * NOTE_S + PAUSE_AFTER_DEMO_S:
            self.phase, self.phase_s = "play", 0.0
            self.detector.disarm()           # a movement under way while the gods played is not seen whole
            self.phase_text.setText("Your turn")
            for other, pipe in self.pipes.items():
                pipe.setColorScale((0.45, 0.45, 0.45, 1) if other in self.unheard else (1, 1, 1, 1))
            self._draw_dots()
            self._point_to_next_pipe()

    def _update_play(self):
        bus, services = self.services.bus, self.services
        angles = self.angles = {a: float(bus.value(f"head.{a}_deg", 0.0)) for a in AXES}
        reached, ended = self.detector.update(self.t_s, angles)
        if reached is not None:
            services.haptics.cue("range_reached")
            services.audio.play_at(PIPES[reached.axis], self.pipes[reached.axis])
            self.pipes[reached.axis].setColorScale(1.6, 1.6, 1.6, 1)
            outcome = self.level.play(reached.axis)
            self._on_outcome(outcome, reached.axis)
        if ended is not None:
            self.pipes[ended.axis].setColorScale(1, 1, 1, 1)
            self._on_movement_end(ended)

    def _on_outcome(self, outcome, axis):
        services = self.services
        if outcome == "correct":
            self.notes_played += 1
            self.last_pipe = axis
            self._point_to_next_pipe()
            services.rewards.collect("shell", reason=f"{axis} note")
            self.phase_text.setText(f"{GOD_WORDS[axis]}: well played")
        elif outcome == "mistake":
            self.mistakes += 1
            services.audio.play("refuse")
            self.phase_text.setText(f"That was the {GOD_WORDS[axis].lower()} god: try the next note again")
        else:
            self.mistakes += 1
            if outcome == "passed over":
                self.passed_over += 1
        self._draw_dots()

    def _point_to_next_pipe(self):
        """A saltation stroke from the last pipe played (the middle one at first) towards the next one."""
        nxt = self.level.expected if self.phase == "play" else None
        if nxt is None:
            return
        here = PIPE_X[self.last_pipe] if self.last_pipe else PIPE_X["rotation"]
        there = PIPE_X[nxt]
        direction = "up" if there == here else ("lateral" if there > here else "medial")
        self.services.haptics.saltation(direction, STROKE_SPEED_M_S)

    def _on_movement_end(self, movement):
        services, p = self.services, self.services.params
        self.arcs_deg[movement.axis] += [s.arc_deg for s in movement.crossings]
        for swing in movement.records():
            reached = movement.reached(swing)
            if reached and math.isfinite(swing.smoothness) and swing.smoothness >= p["smooth_threshold"]:
                self.smooth += 1
                services.rewards.collect("coin", reason="smooth movement")
            services.log.record(
                "head_movement", axis=movement.axis, level=self.level_number, start_s=round(swing.start_s, 3),
                end_s=round(swing.end_s, 3), arc_deg=round(swing.arc_deg, 1), from_deg=round(swing.from_deg, 1),
                to_deg=round(swing.to_deg, 1), required_arc_deg=round(movement.arc_deg, 1),
                through_neutral=swing in movement.crossings, reached_range=reached,
                peak_velocity_dps=round(swing.peak_dps, 1),
                log_dimensionless_jerk=round(swing.smoothness, 3) if math.isfinite(swing.smoothness) else None,
                sparc=round(swing.sparc, 3) if math.isfinite(swing.sparc) else None)
        if self.level.complete:
            self._level_done()
        elif self.level.position == 0 and self.level.replays and self.level.mistakes == 0 and movement.sounded:
            self._demonstrate()          # too many mistakes: the gods play the melody again

    def _level_done(self):
        if self.level.replays < 3:
            self.services.rewards.collect("jade", reason=f"melody of level {self.level_number}")
            self.services.audio.play("bonus")
        if self.level_number >= self.services.params["levels"]:
            levels = self.services.params["levels"]
            if self.passed_over == 0:
                self.finish(True, [f"You played all {levels} melodies.",
                                   f"{self.smooth} smooth movements, {self.mistakes} wrong pipes."])
            else:
                self.finish(False, [f"{levels - self.passed_over} of {levels} melodies played.",
                                    "You keep every artifact you earned."])
            return
        self._next_level()

    def _paint(self):
        levels = self.services.params["levels"]
        self.level_text.setText(f"Level {self.level_number} of {levels}")
        current = self.detector.current
        axis = current.axis if current is not None else (self.level.expected or AXES[0])
        # The swing under way, from its last extreme: it fills the bar only when carried to the other side.
        covered_deg = current.covered_deg(self.angles[axis]) if current is not None else 0.0
        covered = covered_deg / self.ranges[axis]
        self.scale_label.setText(f"{GOD_WORDS[axis]} {covered_deg:.0f} / {self.ranges[axis]:.0f} deg")
        self.scale_bar.set(min(covered, 1.0), (0.2, 0.8, 0.3, 1) if covered >= 1 else (*GOD_COLOURS[axis], 1))
        self.services.avatar.follow(self.services.bus)

    def autopilot_hint(self) -> str | None:
        """For the scripted patient of --autoplay: the head movement the melody wants next."""
        return self.level.expected if self.phase == "play" else None

    def effort_fraction(self):
        total = sum(len(melody(n, self.services.params["start_length"], self.services.params["seed"]))
                    for n in range(1, self.level_number + 1))
        return min(1.0, self.notes_played / max(1, total))

    def measures(self):
        """The study's CROM per axis: the mean arc of the movements carried from one side through neutral to the
        other (None for an axis with none), and how many there were."""
        arcs = dict(self.arcs_deg)
        current = self.detector.current
        if current is not None:           # a movement under way when the game is ended: its swings so far count
            arcs[current.axis] = arcs[current.axis] + [s.arc_deg for s in current.crossings]
        # The study's measures first: the end screen shows the first numbers of this dict.
        return {**{f"mean_{a}_arc_deg": round(sum(v) / len(v), 1) if v else None for a, v in arcs.items()},
                "notes_played": self.notes_played, "smooth_movements": self.smooth, "wrong_pipes": self.mistakes,
                **{f"movements_{a}": len(v) for a, v in arcs.items()}}
