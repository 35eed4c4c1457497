"""The skeleton calibration assistant (reference 4.1, Fig. 4.3), reached from Configure.

The avatar on the left demonstrates the gym motion (T-pose first, then every joint through its range); the patient
follows while the tracker's points appear on the right. Three trials are recorded and calibrated in the
background; the table shows each one's error (formula 4.2) or why it was refused, and suggests the best. The
suggested skeleton then tracks the trial it came from on the right (green bones among the markers it identified,
and the share it followed), so the therapist sees the body it found before accepting it with Enter (the skeleton
is stored with the patient's profile); when no trial was usable, the last refused skeleton is played in red, to
show what went wrong. R records another trial, Esc leaves.
"""
from __future__ import annotations

import numpy as np

from assets.shapes import sphere
from game.avatar import Avatar
from game.calibration_session import TRIAL_S, TRIALS
from game.hud import GREEN, GREY, HIGHLIGHT, WHITE, YELLOW
from game.skeleton_replay import SkeletonReplay
from mocap.calibrate.naming import spoken
from mocap.calibrate.scoring import POOR_FIT
from mocap.poi import JOINT_POIS
from scenes.base import Scene

SCRIPTED_TRIAL_S = 8.0     # scripted runs (a stepped clock: autoplay, tests) record shorter trials
SCRIPTED_TRIALS = 3
TEMPLATE_NAMES = {"full_body": "full body", "upper_body": "upper body", "one_arm": "one arm"}
MAX_POINTS = 64            # marker spheres kept ready (a 36-marker suit plus ghosts)
PAUSE_S = 2.0              # between two trials, to get back into the T-pose
PHASE_S = 2.5              # each part of the demonstrated gym motion
# The table's reason, at most this long: with "trial N: refused: " before it, the panel's width at 16:9 (seen at
# 1024x576: 80 characters end at about nine tenths of it). The refusals' first clauses are written to fit.
REASON_CHARS = 80
REFUSED_BONES = (0.95, 0.35, 0.2, 1)    # a refused skeleton: warm like the table's refusal, apart from the markers


def rms_mm(result) -> float:
    """Formula 4.2 is a mean squared marker distance; its root reads as millimetres on a projector."""
    return float(np.sqrt(result.error_mm2))


def short_reason(result) -> str:
    """One line for the table; the whole reason is in the session log and the command line's JSON."""
    problem = result.problems[0]
    if result.lacked_motion and len(result.lacked_motion) < len(JOINT_POIS):
        first = "did not move: " + ", ".join(spoken(joint) for joint in result.lacked_motion)
    elif result.skeleton is not None and np.isfinite(result.error_mm2) and problem.startswith(POOR_FIT):
        worst = problem.split("worst: ")[-1].split(";")[0]
        names = ", ".join(part.split(" (")[0] for part in worst.split(", ") if part)
        return f"markers fit within {rms_mm(result):.0f} mm only" + (f" (worst: {names})" if names else "")
    else:
        first = problem.split(";")[0]
    if len(first) <= REASON_CHARS:
        return first
    # Cut at a word, so that the line never ends in half a word ("the T-..."), and say it was cut.
    return first[:REASON_CHARS - 3].rsplit(" ", 1)[0].rstrip(" ,(:") + "..."


def gym_demo_pose(t_s: float) -> dict:
    """The demonstrated gym motion at ``t_s``: a T-pose, then arms, elbows, neck, trunk, hips and knees, ankles."""
    phase = int(t_s // PHASE_S) % 7
    s = np.sin(2 * np.pi * (t_s % PHASE_S) / PHASE_S)
    arms_out = {"upper_arm_l": (0, 0, 90), "upper_arm_r": (0, 0, -90)}
    if phase == 0:
        return arms_out
    if phase == 1:
        return {"upper_arm_l": (0, 50 * s, 90 - 40 * s), "upper_arm_r": (0, -50 * s, -90 + 40 * s)}
    if phase == 2:
        bend = 55 * (1 + s)
        return {**arms_out, "forearm_l": (bend, 0, 0), "forearm_r": (-bend, 0, 0)}
    if phase == 3:
        return {**arms_out, "head": (50 * s, 20 * np.sin(4 * np.pi * (t_s % PHASE_S) / PHASE_S), 15 * s)}
    if phase == 4:
        return {**arms_out, "torso": (25 * s, 15 * max(0.0, s), 10 * s)}
    if phase == 5:
        lift = max(0.0, s)
        other = max(0.0, -s)
        return {**arms_out, "thigh_l": (0, 45 * lift, 0), "shin_l": (0, -70 * lift, 0),
                "thigh_r": (0, 45 * other, 0), "shin_r": (0, -70 * other, 0)}
    return {**arms_out, "foot_l": (20 * s, 25 * s, 0), "foot_r": (-20 * s, 25 * s, 0)}


class CalibrationScene(Scene):
    name = "calibration"
    background = (0.06, 0.08, 0.12, 1)

    def setup(self, **_):
        services, hud = self.services, self.hud
        scripted = services.scripted
        # The capture is the rig's (a real tracker's stream, or the simulated patient in front of a simulated one).
        self.session = services.calibration.open(services.profile.patient,
                                                 seconds=SCRIPTED_TRIAL_S if scripted else TRIAL_S,
                                                 trials=SCRIPTED_TRIALS if scripted else TRIALS)
        self.pause_s = 0.0
        self.saved_path = None
        self.logged: set[int] = set()
        self.replay: SkeletonReplay | None = None       # the skeleton played back, once a trial is calibrated
        self.replayed = None                            # the calibration it shows
        self.replay_s = 0.0
        self.replay_frame = 0
        self.showing = (None, None, None)               # the calibration, its replay and why none, on screen
        hud.title(f"Skeleton calibration: {services.profile.alias}")
        self.add_lights()
        self.avatar = Avatar(self.world, services.skeleton)
        self.avatar.root.setPos(-1.1, 4.5, -0.55)
        self.avatar.root.setH(180)      # facing the patient, as a demonstrator does
        self.cloud_root = self.world.attachNewNode("markers")
        self.cloud_root.setPos(1.1, 4.5, -0.6)
        self.points = []
        for _ in range(MAX_POINTS):
            ball = sphere(0.03, (1.0, 0.85, 0.2, 1), rings=4, segments=6)
            ball.reparentTo(self.cloud_root)
            ball.hide()
            self.points.append(ball)
        services.camera.setPos(0, -1.8, 0.9)
        services.camera.lookAt(0, 4.5, -0.05)
        # Below the notice line under the title bar ("Skeleton saved …"), above the avatar's head.
        hud.text("follow me", (-0.62, 0.585), fg=GREY, scale=0.07)
        self.pane_label = hud.text("what the cameras see", (0.75, 0.585), fg=GREY, scale=0.07)
        hud.panel(-services.aspect + 0.08, services.aspect - 0.08, -0.97, -0.36)
        self.status = hud.text("", (-services.aspect + 0.16, -0.46), align="left", scale=0.08, fg=WHITE,
                               wordwrap=2 * services.aspect / 0.085)
        # Four rows, the last a line's height clear of the key hint below them.
        self.rows = [hud.text("", (-services.aspect + 0.16, -0.59 - 0.08 * i), align="left", scale=0.066)
                     for i in range(4)]
        self.hint = hud.text("", (0, -0.92), fg=GREY, scale=0.066)
        self._paint()

    # --- frame -----------------------------------------------------------------------------------
    def update(self, dt_s):
        super().update(dt_s)
        controls, session = self.services.controls, self.session
        session.update(dt_s)
        self.avatar.apply_pose(gym_demo_pose(self.elapsed_s if session.recording else 0.0))
        self._play_back(dt_s)
        if session.recording is None and len(session.trials) < session.wanted and session.trials:
            self.pause_s += dt_s
            if self.pause_s >= PAUSE_S:
                self.pause_s = 0.0
                self._start()
        for state in session.trials:
            if state.result is not None and state.number not in self.logged:
                self.logged.add(state.number)       # every trial's outcome, whole, for the therapist's record
                self.services.session.event("calibration_trial", **state.result.summary())
        if controls.consume("back"):
            self.services.flow.go("Configure")
            return
        if controls.consume("repeat") and session.recording is None:
            session.wanted = len(session.trials) + 1
            self._start()
        if controls.consume("select"):
            if not session.trials:
                self._start()
            elif session.finished and session.best() is not None and self.saved_path is None:
                self._accept()
        self._paint()

    def _play_back(self, dt_s: float) -> None:
        """The tracker's points while recording; afterwards the skeleton worth looking at, tracking its trial."""
        session = self.session
        shown = None
        if session.recording is None and len(session.trials) >= session.wanted and session.results:
            # The best so far once every trial is recorded, even while the last is still calibrating: something to
            # look at meanwhile. Asking for it queues its tracking (`CalibrationSession.replay`), never during a
            # recording, which must keep its frame rate.
            shown = session.best() or next((r for r in reversed(session.results) if session.replay(r) is not None),
                                           None)
        tracked = session.replay(shown) if shown is not None else None     # None too while still tracking
        problem = session.replay_problem(shown) if shown is not None else None
        if any(new is not old for new, old in zip((shown, tracked, problem), self.showing, strict=True)):
            self.showing = (shown, tracked, problem)
            if self.replay is not None:
                self.replay.remove()
            self.replay, self.replayed, self.replay_s = None, None, 0.0
            if tracked is not None:
                colour = GREEN if shown.ok else REFUSED_BONES
                self.replay, self.replayed = SkeletonReplay(self.cloud_root, tracked, colour), shown
                verdict = "calibrated skeleton" if shown.ok else "refused skeleton"
                self.pane_label.setText(f"{verdict}, {shown.source}\nfollows {tracked.labelled_fraction:.0%} "
                                        "of its markers")
            elif problem is not None:
                self.pane_label.setText(f"{shown.source}: the skeleton cannot be shown")
                self.services.session.event("calibration_replay_failed", trial=shown.source, problem=problem)
            elif shown is not None:
                # Its tracking is queued behind any calibration still running: say so, not "what the cameras
                # see" over an empty pane.
                self.pane_label.setText(f"{shown.source}: tracking its skeleton\nto show it here ...")
            else:
                self.pane_label.setText("what the cameras see")
        if self.replay is None:
            self._show_points(session.current_points_mm())
            return
        tracked = self.replay.replay
        self.replay_s += dt_s
        self.replay_frame = int(self.replay_s * tracked.rate_hz) % max(1, tracked.frames)
        self.replay.show_frame(self.replay_frame)
        self._show_points(tracked.markers_mm[self.replay_frame] if tracked.frames else np.zeros((0, 3)))

    def _start(self) -> None:
        self.elapsed_s = 0.0
        self.session.start_trial()
        self.services.audio.play("move")

    def _accept(self) -> None:
        services = self.services
        best = self.session.best()
        self.saved_path = self.session.accept(services.store.folder(services.profile.patient))
        services.profile.log("skeleton", None, {"trial": best.source, "error_mm2": round(best.error_mm2, 1),
                                           "segments": len(best.skeleton.segments)},
                        "accepted on the calibration assistant")
        services.save_profile()
        services.session.event("skeleton_calibrated", trial=best.source, error_mm2=round(best.error_mm2, 1))
        services.notices.post(f"Skeleton saved ({best.source}, markers fit within {rms_mm(best):.1f} mm)")

    def _show_points(self, points_mm: np.ndarray) -> None:
        shown = 0
        for p in points_mm:
            if shown >= MAX_POINTS:
                break
            if np.isfinite(p).all():
                # Tracker: x forward, y left, z up (mm); the patient faces us, so their left is our right.
                self.points[shown].setPos(p[1] / 1000.0, -p[0] / 1000.0, p[2] / 1000.0)
                self.points[shown].show()
                shown += 1
        for ball in self.points[shown:]:
            ball.hide()

    # --- text ------------------------------------------------------------------------------------
    def _paint(self) -> None:
        session = self.session
        if session.recording is not None:
            self.status.setText(f"Trial {session.recording.number} of {session.wanted}: follow the figure "
                                f"({session.seconds_left:.0f} s left)")
            hint = "Esc stop"
        elif not session.trials:
            self.status.setText("Stand in the T-pose, arms out. Enter starts the first gym motion.")
            hint = "Enter start   Esc back"
        elif len(session.trials) < session.wanted:
            self.status.setText("Back to the T-pose: the next trial starts in a moment")
            hint = "Esc back"
        elif session.calibrating:
            self.status.setText("Calibrating the skeleton from the trials...")
            hint = "Esc back"
        else:
            best = session.best()
            if self.saved_path is not None:
                self.status.setText("Skeleton saved with the patient's profile.")
                hint = "R record another   Esc back"
            elif best is None:
                self.status.setText("No trial gave a usable skeleton: see why below, then record again.")
                hint = "R record another   Esc back"
            else:
                self.status.setText(f"Suggested: {best.source}, markers fit within {rms_mm(best):.1f} mm. "
                                    "Enter accepts it.")
                hint = "Enter accept   R record another   Esc back"
        self.status["fg"] = WHITE
        best = session.best() if session.finished else None
        for row, state in zip(self.rows, session.trials[-4:], strict=False):
            result = state.result
            if result is None:
                text, colour = (f"trial {state.number}: recording", WHITE) if state is session.recording else \
                    (f"trial {state.number}: calibrating...", GREY)
            elif result.ok:
                named = TEMPLATE_NAMES.get(result.skeleton.template, "bones numbered")
                text = (f"trial {state.number}: markers fit within {rms_mm(result):.1f} mm, "
                        f"{len(result.skeleton.segments)} segments, {len(result.marker_names)} markers, {named}")
                colour = HIGHLIGHT if result is best else GREEN
            else:
                text, colour = f"trial {state.number}: refused: {short_reason(result)}", YELLOW
            row.setText(("> " if result is not None and result is best else "   ") + text)
            row["fg"] = colour
        for row in self.rows[len(session.trials[-4:]):]:
            row.setText("")
        self.hint.setText(hint)

    def teardown(self):
        self.session.close()
