"""Face of Cronos: the rock face, the holds, the muscle bars. Built only on the mini-game API.

Haptic feedback (``services.haptics``): while the chosen arm is ready to reach, guidance pulls its forearm towards
the height of the next hold (the tactors on the side it should move to); after a reach, while that side's upper
trapezius stays above the relaxation threshold, the "relax" cue every few seconds; a hold reached, "success".
"""
from __future__ import annotations

from game.minigame_api import Commands, MiniGame, Parameter

from .rules import ARMS, ArmChoice, Climb, ReachTracker, Shoulder

ARTIFACT_BY_ARM = {"left": "shell", "right": "coin"}    # the arm chosen decides what is found
WALL_WIDTH_M = 14.0
REST_WRIST_M = 0.80            # wrist height with the arm hanging (the simulated and typical adult)
CLIMB_GLIDE_S = 0.8            # the climber moves up smoothly after a reach
GREEN, AMBER, RED = (0.2, 0.8, 0.3, 1), (0.95, 0.75, 0.1, 1), (0.9, 0.25, 0.2, 1)
FOREARM_M = 0.27               # the elbow is this far below the wrist at the top of a reach
RELAX_CUE_EVERY_S = 3.0        # the "relax" cue repeats this often while the shoulder stays tense after a reach
FOREARM = {"left": "forearm_l", "right": "forearm_r"}     # the avatar's segment guided for each arm


class FaceOfCronos(MiniGame):
    name = "Face of Cronos"
    description = ("Climb the giant's face. Say \"left\" or \"right\" to choose an arm, reach overhead to the "
                   "next hold, then let your shoulders relax before the next reach.")
    rationale = ("Overhead reaching for shoulder mobility with live feedback of both upper trapezius muscles; "
                 "quick, deep relaxation between reaches is rewarded, because chronic neck pain goes with "
                 "too little rest in the trapezius.")
    signals = ("reach.left.height_m", "reach.right.height_m", "emg.trapezius_left.rms_uv",
               "emg.trapezius_right.rms_uv")
    site = "cliff"
    haptics_hud_pos = (-0.92, 0.15)    # the tactors' figure, right of the shoulders' panel
    # The study's reach (7.5.1.4): the mean of each reach's top, per arm, as the profile's baselines are.
    baseline_measures = {"mean_reach_left_m": "reach_height_left_m", "mean_reach_right_m": "reach_height_right_m"}
    parameters = {
        "reaches": Parameter(int, 10, "Number of reaches", unit="reaches", range=(3, 40)),
        "face_height_m": Parameter(float, 6.0, "Height of the rock face", unit="m", range=(2.0, 30.0), step=0.5),
        "goal_height_left_m": Parameter(float, 1.9, "Goal reach height, left wrist", unit="m", range=(1.2, 2.6),
                                        step=0.05, default_from="goal.reach_height_left_m"),
        "goal_height_right_m": Parameter(float, 1.9, "Goal reach height, right wrist", unit="m", range=(1.2, 2.6),
                                         step=0.05, default_from="goal.reach_height_right_m"),
        "target_height_left_m": Parameter(float, 1.85, "Height that reaches a hold, left", unit="m",
                                          range=(1.1, 2.6), step=0.05, default_from="baseline.reach_height_left_m"),
        "target_height_right_m": Parameter(float, 1.85, "Height that reaches a hold, right", unit="m",
                                           range=(1.1, 2.6), step=0.05,
                                           default_from="baseline.reach_height_right_m"),
        "relax_threshold_uv": Parameter(float, 15.0, "Relaxed below", unit="uV", range=(2.0, 80.0), step=1.0,
                                        default_from="baseline.emg_relax_threshold_uv"),
        "quick_relax_s": Parameter(float, 3.0, "Quick relaxation within", unit="s", range=(0.5, 10.0), step=0.5),
    }

    def start(self, services):
        super().start(services)
        p = services.params
        self.goals_m = {arm: p[f"goal_height_{arm}_m"] for arm in ARMS}
        self.targets_m = {arm: p[f"target_height_{arm}_m"] for arm in ARMS}
        self.climb = Climb(p["face_height_m"], p["reaches"], self.goals_m, REST_WRIST_M)
        self.trackers = {arm: ReachTracker(arm, REST_WRIST_M) for arm in ARMS}
        self.choice = ArmChoice()
        self.shoulder = Shoulder()
        self._tops_seen: dict[str, float] = {}     # time of the last reach top the rig published, per arm
        self.records = []
        self.pending = {}
        self.shown_m = 0.0
        self.t_s = 0.0
        # Both trapezius envelopes while each arm reaches (co-contraction), and all game long (rest time).
        self.during = {"left": [], "right": []}
        self.cocontraction = {}
        self.envelopes = {"left": [], "right": []}
        self.commands = Commands(services)
        self._relax_cue_s = float("-inf")
        self._build_world()
        self._build_hud()
        services.audio.play("start")

    def _build_world(self):
        s, world, p = self.services.shapes, self.services.world, self.services.params
        height = p["face_height_m"]
        wall = s.box(WALL_WIDTH_M, 3.0, height + 5.0, (0.5, 0.47, 0.44))
        wall.reparentTo(world)
        wall.setPos(0, 2.5, -1.0)
        ground = s.disc(60, (0.85, 0.78, 0.55))
        ground.reparentTo(world)
        ground.setZ(-0.9)
        for side in (-1, 1):   # the giant's eyes and brow at the top: the goal
            eye = s.box(1.6, 0.3, 0.8, (0.05, 0.04, 0.04))
            eye.reparentTo(world)
            eye.setPos(side * 2.4, 0.95, height + 1.6)
            brow = s.box(2.6, 0.6, 0.5, (0.4, 0.37, 0.34))
            brow.reparentTo(world)
            brow.setPos(side * 2.4, 0.9, height + 2.5)
        self.holds = []
        for i in range(p["reaches"]):
            z = (i + 1) * self.climb.step_m + 1.9
            hold = s.box(0.5, 0.35, 0.25, (0.75, 0.6, 0.38))
            hold.reparentTo(world)
            hold.setPos(-0.35 if i % 2 == 0 else 0.35, 0.85, z)
            self.holds.append(hold)
        top = s.box(3.0, 1.2, 0.3, (1.0, 0.8, 0.2))
        top.reparentTo(world)
        top.setPos(0, 0.6, height + 0.1)
        top.setLightOff()

    def _build_hud(self):
        hud = self.services.hud
        hud.title(self.name)
        hud.panel(-1.75, -1.2, -0.98, 0.6)
        hud.text("Shoulders", (-1.475, 0.5), scale=0.066)
        self.emg_bars = {arm: hud.bar((x, -0.75), (0.12, 1.1)) for arm, x in (("left", -1.66), ("right", -1.41))}
        hud.text("L", (-1.6, -0.86), scale=0.066)
        hud.text("R", (-1.35, -0.86), scale=0.066)
        self.emg_scale_uv = 120.0
        for bar in self.emg_bars.values():
            bar.set_marker(self.services.params["relax_threshold_uv"] / self.emg_scale_uv)
        hud.panel(1.3, 1.75, -0.98, 0.6)
        hud.text("Hand", (1.525, 0.5), scale=0.066)
        self.hand_bar = hud.bar((1.465, -0.75), (0.12, 1.1))
        self.hand_scale_m = 2.6
        self.hand_bar.set_marker(self.targets_m["left"] / self.hand_scale_m)
        self.status = hud.text("", (0, 0.6), scale=0.085)
        self.prompt = hud.text("Say \"left\" or \"right\" to choose an arm", (0, -0.8), scale=0.085,
                               fg=(1, 0.9, 0.3, 1))

    # --- frame -----------------------------------------------------------------------------------
    def update(self, dt_s):
        bus, p = self.services.bus, self.services.params
        self.t_s += dt_s
        self._choose_arm()
        levels = {arm: bus.value(f"emg.trapezius_{arm}.rms_uv") for arm in ("left", "right")}
        if all(isinstance(v, (int, float)) for v in levels.values()):
            for arm in levels:
                self.envelopes[arm].append(levels[arm])
        for arm, tracker in self.trackers.items():
            height = bus.value(f"reach.{arm}.height_m")
            if height is None:
                continue
            emg = levels[arm]
            other = levels["right" if arm == "left" else "left"]
            if tracker.current is not None and isinstance(emg, (int, float)) and isinstance(other, (int, float)):
                self.during[arm].append((emg, other))
            ended, relaxed = tracker.update(self.t_s, height, bus.value(f"hand.{arm}.pos_m"), emg,
                                            p["relax_threshold_uv"], chosen_arm=self.arm)
            self._watch_shoulder(arm, tracker.current or ended)
            if tracker.current is not None and arm in self.pending:      # reached again before relaxing
                self._log(self.pending.pop(arm))
            if ended is not None:
                self._on_reach(ended)
            if relaxed is not None:
                self._on_relaxed(relaxed)
        self._haptics(levels)
        self._paint(dt_s)
        if self.climb.over and not self.trackers["left"].current and not self.trackers["right"].current:
            self._finish()

    @property
    def arm(self):
        return self.choice.arm

    def _haptics(self, levels):
        """Guidance to the next hold while the chosen arm is ready or reaching; "relax" while it should let go."""
        services, haptics = self.services, self.services.haptics
        for arm in ARMS:
            if arm != self.arm or arm in self.pending or self.climb.over:
                haptics.stop_guiding(FOREARM[arm])
        arm = self.arm
        if arm is None or not haptics.enabled:
            return
        emg = levels.get(arm)
        if arm in self.pending:       # the reach is over: let the shoulder drop
            tense = isinstance(emg, (int, float)) and emg >= services.params["relax_threshold_uv"]
            if tense and self.t_s - self._relax_cue_s >= RELAX_CUE_EVERY_S:
                self._relax_cue_s = self.t_s
                haptics.cue("relax")
            return
        if self.climb.over:
            return
        # The elbow where it is when the wrist is at the hold's height (the avatar climbs with the game).
        avatar, world = services.avatar, services.world
        elbow = avatar.joint(FOREARM[arm]).getPos(world)
        top_z = avatar.root.getZ(world) + self.targets_m[arm] - FOREARM_M
        haptics.guide(FOREARM[arm], target_position_m=(elbow.x, elbow.y, top_z))

    def _choose_arm(self):
        # Honoured on this frame, also mid-reach: the reach under way keeps the arm chosen when it began.
        if self.choice.update(self.t_s, self.commands.poll()):
            self.services.audio.play("select")
            self.hand_bar.set_marker(self.targets_m[self.arm] / self.hand_scale_m)

    def _watch_shoulder(self, arm, reach):
        """The rig's reach top (peak and height above the shoulder) gives the shoulder's height at that top."""
        bus = self.services.bus
        top, above = bus.get(f"reach.{arm}.peak_m"), bus.get(f"reach.{arm}.above_shoulder_m")
        if top is None or above is None or top.time_s <= self._tops_seen.get(arm, float("-inf")):
            return
        self._tops_seen[arm] = top.time_s
        if isinstance(top.value, (int, float)) and isinstance(above.value, (int, float)):
            height = self.shoulder.seen(arm, top.value, above.value)
            if reach is not None:
                reach.shoulder_m = height

    def _on_reach(self, reach):
        services = self.services
        pairs = self.during[reach.arm]
        if pairs:
            active, other = zip(*pairs, strict=True)
            self.cocontraction[id(reach)] = round(services.emg.cocontraction(active, other), 3)
        self.during[reach.arm] = []
        if reach.arm != reach.chosen_arm:
            self.status.setText("That was the other arm: say its side first")
            return
        if reach.shoulder_m is None:          # no top of its own from the rig: the shoulder as seen so far
            reach.shoulder_m = self.shoulder.height_m(reach.arm)
        climbed, reached = self.climb.add(reach.arm, reach.peak_m, self.targets_m[reach.arm])
        if reached:
            services.rewards.collect(ARTIFACT_BY_ARM[reach.arm], reason=f"{reach.arm} reach to a hold")
            services.haptics.cue("success")
        services.audio.play("collect" if reached else "move")
        self.status.setText(f"{'A hold!' if reached else 'Not quite the hold'}  +{climbed:.2f} m")
        self.pending[reach.arm] = reach
        self.records.append(reach)

    def _on_relaxed(self, reach):
        services, p = self.services, self.services.params
        if reach in self.records and reach.relax_s is not None and reach.relax_s <= p["quick_relax_s"]:
            services.rewards.collect("shell", reason="quick relaxation")
            self.status.setText(f"Relaxed in {reach.relax_s:.1f} s: a shell for you")
        if reach.arm in self.pending and self.pending[reach.arm] is reach:
            self._log(self.pending.pop(reach.arm))

    def _log(self, reach):
        above = reach.above_shoulder_m
        self.services.log.record("reach", arm=reach.arm, start_s=round(reach.start_s, 3),
                                 peak_s=round(reach.peak_s, 3), movement_time_s=round(reach.movement_time_s, 3),
                                 peak_velocity_m_s=round(reach.peak_speed_m_s, 3), max_height_m=round(reach.peak_m, 3),
                                 above_shoulder_m=None if above is None else round(above, 3),
                                 relaxation_s=reach.relax_s, cocontraction=self.cocontraction.get(id(reach)),
                                 wrist_path_m=reach.path)

    def _paint(self, dt_s):
        services, bus, climb = self.services, self.services.bus, self.climb
        for arm, bar in self.emg_bars.items():
            emg = bus.value(f"emg.trapezius_{arm}.rms_uv", 0.0)
            relaxed = emg < services.params["relax_threshold_uv"]
            bar.set(emg / self.emg_scale_uv, GREEN if relaxed else (AMBER if emg < 3 * services.params[
                "relax_threshold_uv"] else RED))
        arm = self.arm or "left"
        height = bus.value(f"reach.{arm}.height_m", REST_WRIST_M)
        self.hand_bar.set(height / self.hand_scale_m, GREEN if height >= self.targets_m[arm] else AMBER)
        self.shown_m += (climb.climbed_m - self.shown_m) * min(1.0, dt_s / CLIMB_GLIDE_S * 3)
        services.avatar.root.setPos(0, 0.45, self.shown_m)
        services.avatar.follow(bus)
        services.camera.setPos(0, -9.0, self.shown_m + 1.0)
        services.camera.lookAt(0, 1.0, self.shown_m + 2.6)     # up the face: the holds still to come
        next_hold = min(len(self.holds) - 1, climb.reaches_used)
        for i, hold in enumerate(self.holds):
            hold.setColorScale((1.6, 1.4, 0.4, 1) if i == next_hold else (1, 1, 1, 1))
        left = climb.reaches_allowed - climb.reaches_used
        if self.arm is None:
            self.prompt.setText("Say \"left\" or \"right\" to choose an arm")
        else:
            tense = bus.value(f"emg.trapezius_{self.arm}.rms_uv", 0.0) >= services.params["relax_threshold_uv"]
            hint = "Let your shoulders drop and relax" if tense and not self.trackers[self.arm].current \
                else f"Reach up with your {self.arm} arm"
            self.prompt.setText(f"{hint}\n{climb.remaining_m:.1f} m to the top, {left} reaches left")

    def _finish(self):
        climb, services = self.climb, self.services
        for arm in list(self.pending):
            self._log(self.pending.pop(arm))
        if climb.at_top:
            services.rewards.collect("jade", reason="top of the face")
            services.rewards.collect("mask", reason="top of the face")
            self.finish(True, [f"You reached the top with {climb.reaches_used} reaches.",
                               f"{climb.holds} holds reached; mean reach {self._mean('peak_m'):.2f} m."])
        else:
            self.finish(False, [f"{climb.remaining_m:.1f} m short of the top after {climb.reaches_used} reaches.",
                                "You keep every artifact from the climb."])

    def _mean(self, attribute, arm=None):
        values = [getattr(r, attribute) for r in self.records
                  if getattr(r, attribute) is not None and arm in (None, r.arm)]
        return sum(values) / len(values) if values else 0.0

    def effort_fraction(self):
        return self.climb.reaches_used / self.climb.reaches_allowed

    def measures(self):
        """The study's reach per arm (7.5.1.4): the mean of each counted reach's top (where the wrist's vertical
        velocity crosses zero), above the floor and above the shoulder; None for an arm that did not reach."""
        relax = [r.relax_s for r in self.records if r.relax_s is not None]
        per_arm = {}
        for arm in ARMS:
            reaches = [r for r in self.records if r.arm == arm]
            above = [r.above_shoulder_m for r in reaches if r.above_shoulder_m is not None]
            per_arm[arm] = {
                f"mean_reach_{arm}_m": round(self._mean("peak_m", arm), 3) if reaches else None,
                f"mean_reach_{arm}_above_shoulder_m": round(sum(above) / len(above), 3) if above else None,
                f"reaches_{arm}": len(reaches),
                f"best_{arm}_m": round(max(r.peak_m for r in reaches), 3) if reaches else None,
            }
        # The study's measures first: the end screen shows the first numbers of this dict.
        return {"mean_reach_left_m": per_arm["left"]["mean_reach_left_m"],
                "mean_reach_right_m": per_arm["right"]["mean_reach_right_m"],
                "holds": self.climb.holds, **per_arm["left"], **per_arm["right"],
                "mean_reach_m": round(self._mean("peak_m"), 3) if self.records else None,
                "mean_relax_s": round(sum(relax) / len(relax), 2) if relax else None,
                "climbed_m": round(self.climb.climbed_m, 2), "reaches": self.climb.reaches_used,
                "mean_cocontraction": round(sum(self.cocontraction.values()) / len(self.cocontraction), 3)
                if self.cocontraction else None,
                **{f"rest_time_{arm}": round(self.services.emg.relative_rest_time(self.envelopes[arm], threshold), 3)
                   for arm in ARMS if self.envelopes[arm]
                   for threshold in [self.services.params["relax_threshold_uv"]]}}
