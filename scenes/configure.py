"""The therapist's configuration on the ship (reference 7.3.1).

*Baselines and goals*: pick a parameter; the avatar demonstrates the movement; the patient imitates
while the system measures from the bus; Enter keeps the value as the baseline (the goal follows by the
parameter's percentage), R repeats, G keeps it as the goal instead (captured while the therapist
assists), Left/Right correct the goal for the next session. Every change lands in the profile's history.

*Mini-games*: each game's controls, generated from its typed parameters: Up/Down picks a parameter,
Left/Right changes it within its range, Enter saves, Esc goes back without saving.
"""
from __future__ import annotations

from game.avatar import Avatar
from game.hud import GREY, HIGHLIGHT, WHITE, YELLOW
from game.measurement import DEMO_S, MEASURE_S, Measurement, demo_pose
from game.parameters import resolve
from profiles.parameters import PARAMETERS, goal_from_baseline
from scenes.base import Scene

GOAL_STEP_PERCENT = 2.0     # Left/Right move the goal by this share of the baseline


def move_row(controls, row: int, count: int) -> int:
    """Up/Down through a list of ``count`` rows, wrapping around."""
    if controls.consume("up"):
        row = (row - 1) % count
    if controls.consume("down"):
        row = (row + 1) % count
    return row


class ConfigureScene(Scene):
    name = "configure"
    background = (0.08, 0.12, 0.18, 1)

    def setup(self, **_):
        services, hud = self.services, self.hud
        hud.title(f"Configure: {services.profile.alias} ({services.profile.patient})")
        items = [("baselines", "Baselines and goals"), ("calibration", "Skeleton calibration")] + \
            [(g, e.cls.name) for g, e in services.minigames.items()] + [("back", "Back to the ship")]
        left = -services.aspect + 0.08
        self.left_panel = hud.panel(left, left + 1.2, -0.95, 0.66)
        self.left_title = hud.text("Configure", (left + 0.6, 0.55), fg=YELLOW)
        self.menu = hud.menu(items, pos=(left + 0.6, 0.4), width=1.1, scale=0.07)
        self.editor = None
        self.editing = None
        self.baselines = None          # the baselines panel, while it is open
        self.measuring = None
        self.add_lights()
        self.avatar = Avatar(self.world, services.skeleton)
        self.avatar.root.setPos(0.0, 4.5, -0.9)
        self.avatar.root.setH(180)     # facing the patient, as a demonstrator does
        self.avatar.root.hide()
        services.camera.setPos(0, -1.0, 0.9)
        services.camera.lookAt(0, 4.5, 0.2)
        # While a movement is measured the lists step aside: the avatar and one line of text remain.
        self.measure_layer = hud.root.attachNewNode("measure")
        hud.panel(-services.aspect + 0.08, services.aspect - 0.08, -0.95, -0.55, parent=self.measure_layer)
        self.measure_big = hud.text("", (0, -0.67), scale=0.085, fg=WHITE, parent=self.measure_layer)
        self.measure_layer.hide()

    def open_editor(self, game_id: str) -> None:
        services = self.services
        cls = services.minigames[game_id].cls
        self.editing = game_id
        self.values, notices = resolve(cls.parameters, services.settings.get(game_id), services.profile.values())
        for notice in notices:
            services.notices.post(notice)
        self.keys = list(cls.parameters)
        self.row = 0
        self.editor = self.hud.root.attachNewNode("editor")
        x0 = -services.aspect + 1.4
        self.hud.panel(x0, services.aspect - 0.08, -0.95, 0.66, parent=self.editor)
        self.hud.text(cls.name, (x0 + 0.05, 0.55), fg=YELLOW, align="left", parent=self.editor)
        self.hud.text(cls.rationale, (x0 + 0.05, 0.45), fg=GREY, align="left", scale=0.066,
                      wordwrap=(services.aspect - x0) / 0.068, parent=self.editor)
        self.rows = []
        y = 0.2
        for _ in self.keys:
            label = self.hud.text("", (x0 + 0.05, y), align="left", parent=self.editor)
            self.rows.append(label)
            y -= 0.11
        self.hint = self.hud.text("Up/Down choose   Left/Right change   Enter save   Esc cancel",
                                  (x0 + 0.05, -0.86), align="left", fg=GREY, scale=0.066, parent=self.editor)
        self._paint()

    def _paint(self) -> None:
        cls = self.services.minigames[self.editing].cls
        for i, key in enumerate(self.keys):
            parameter = cls.parameters[key]
            low_high = f"  ({parameter.range[0]:g}..{parameter.range[1]:g})" if parameter.range else ""
            marker = "> " if i == self.row else "   "
            self.rows[i].setText(f"{marker}{parameter.label}: {parameter.format(self.values[key])}{low_high}")
            self.rows[i]["fg"] = HIGHLIGHT if i == self.row else WHITE

    def close_editor(self, save: bool) -> None:
        services = self.services
        if save:
            old = services.settings.get(self.editing, {})
            services.settings[self.editing] = dict(self.values)
            services.profile.log(f"settings.{self.editing}", old, dict(self.values), "set on the configuration screen")
            services.save_profile()
            services.session.event("configuration", game=self.editing, old=old, new=self.values)
            services.notices.post(f"Saved the settings of {services.minigames[self.editing].cls.name}")
        self.editor.removeNode()
        self.editor = self.editing = None

    # --- baselines and goals ---------------------------------------------------------------------
    def open_baselines(self) -> None:
        services, hud = self.services, self.hud
        self.baselines = hud.root.attachNewNode("baselines")
        x0 = -services.aspect + 1.4
        hud.panel(x0, services.aspect - 0.08, -0.95, 0.66, parent=self.baselines)
        hud.text("Baselines and goals", (x0 + 0.05, 0.55), fg=YELLOW, align="left", parent=self.baselines)
        self.keys = list(PARAMETERS)
        self.row = 0
        self.rows = [hud.text("", (x0 + 0.05, 0.42 - 0.09 * i), align="left", scale=0.066, parent=self.baselines)
                     for i in range(len(self.keys))]
        self.measure_text = hud.text("", (x0 + 0.05, -0.42), align="left", scale=0.07, fg=WHITE,
                                     wordwrap=(services.aspect - x0) / 0.075, parent=self.baselines)
        hud.text("Enter measure   Left/Right goal   Esc back", (x0 + 0.05, -0.86), align="left", fg=GREY,
                 scale=0.066, parent=self.baselines)
        self._paint_baselines()

    def _paint_baselines(self) -> None:
        profile = self.services.profile
        for i, key in enumerate(self.keys):
            p = PARAMETERS[key]
            measured = "" if key in profile.baselines else "  (not measured)"
            marker = "> " if i == self.row else "   "
            self.rows[i].setText(f"{marker}{p.label}: {profile.baseline(key):g} -> goal {profile.goal(key):g} "
                                 f"{p.unit}{measured}")
            self.rows[i]["fg"] = HIGHLIGHT if i == self.row else WHITE

    def close_baselines(self) -> None:
        if self.measuring is not None:
            self._show_measuring(False)
        self.baselines.removeNode()
        self.baselines = self.measuring = None

    def _start_measuring(self) -> None:
        self.measuring = Measurement(self.keys[self.row])
        self.measure_s = 0.0
        self._show_measuring(True)

    def _show_measuring(self, on: bool) -> None:
        for node in (self.left_panel, self.left_title, self.menu.root, self.baselines):
            node.hide() if on else node.show()
        self.measure_layer.show() if on else self.measure_layer.hide()
        self.avatar.root.show() if on else self.avatar.root.hide()

    def _update_measuring(self, dt_s: float) -> None:
        services, m = self.services, self.measuring
        controls = services.controls
        self.measure_s += dt_s
        label = PARAMETERS[m.parameter].label
        if self.measure_s < DEMO_S:
            self.avatar.apply_pose(demo_pose(m.demo, self.measure_s))
            self.measure_big.setText(f"{label}: watch the avatar.\n{m.instruction}.")
            return
        if self.measure_s < DEMO_S + MEASURE_S:
            self.avatar.apply_pose(demo_pose(m.demo, self.measure_s))
            m.add(*(services.bus.value(s) for s in m.signals))
            value = m.result()
            left = DEMO_S + MEASURE_S - self.measure_s
            self.measure_big.setText(f"Now you: {m.instruction.lower()}.\nMeasuring {left:.0f} s ... "
                                      f"{'-' if value is None else f'{value:g}'} {PARAMETERS[m.parameter].unit}")
            return
        self.avatar.apply_pose({k: (0, 0, 0) for k in ("upper_arm_l", "upper_arm_r", "head", "thigh_l", "thigh_r")})
        value = m.result()
        if value is None:
            self.measure_big.setText(f"{label}: no signal arrived.\nR repeats, Esc goes back.")
        else:
            self.measure_big.setText(f"{label}: measured {value:g} {PARAMETERS[m.parameter].unit}.\n"
                                      "Enter keep as baseline   G keep as goal   R repeat   Esc back")
        if controls.consume("repeat"):
            self._start_measuring()
        elif value is not None and controls.consume("select"):
            self._keep(m.parameter, value, as_goal=False)
        elif value is not None and controls.consume("goal"):
            self._keep(m.parameter, value, as_goal=True)
        elif controls.consume("back"):
            self.measuring = None
            self._show_measuring(False)
            self.measure_text.setText("")

    def _keep(self, parameter: str, value: float, as_goal: bool) -> None:
        services = self.services
        if as_goal:
            services.profile.set_goal(parameter, value, why="captured on the ship, the therapist assisting")
        else:
            services.profile.set_baseline(parameter, value, why="measured on the ship")
            if parameter in services.profile.goals:   # a new baseline moves the goal by its percentage too
                services.profile.set_goal(parameter, goal_from_baseline(parameter, value,
                                                                   services.profile.goal_percent.get(parameter)),
                                     why="computed from the new baseline")
        services.save_profile()
        services.session.event("configuration", parameter=parameter, value=value, as_goal=as_goal)
        services.audio.play("collect")
        self.measuring = None
        self._show_measuring(False)
        self.measure_text.setText(f"Saved: {PARAMETERS[parameter].label} {'goal' if as_goal else 'baseline'} "
                                  f"{value:g} {PARAMETERS[parameter].unit}")
        self._paint_baselines()

    def _update_baselines(self, dt_s: float) -> None:
        controls, profile = self.services.controls, self.services.profile
        if self.measuring is not None:
            self._update_measuring(dt_s)
            return
        self.row = move_row(controls, self.row, len(self.keys))
        for action, direction in (("left", -1), ("right", 1)):
            if controls.consume(action):
                key = self.keys[self.row]
                step = profile.baseline(key) * GOAL_STEP_PERCENT / 100.0
                profile.set_goal(key, max(0.0, profile.goal(key) + direction * step), why="corrected by the therapist")
                self.services.save_profile()
        if controls.consume("select"):
            self._start_measuring()
        elif controls.consume("back"):
            self.close_baselines()
            return
        self._paint_baselines()

    def update(self, dt_s):
        super().update(dt_s)
        controls = self.services.controls
        if self.baselines is not None:
            self._update_baselines(dt_s)
            return
        if self.editor is not None:
            cls = self.services.minigames[self.editing].cls
            if self.keys:
                self.row = move_row(controls, self.row, len(self.keys))
                for action, direction in (("left", -1), ("right", 1)):
                    if controls.consume(action):
                        key = self.keys[self.row]
                        self.values[key] = cls.parameters[key].step_value(self.values[key], direction)
                        self.services.audio.play("move")
                self._paint()
            if controls.consume("select"):
                self.close_editor(save=True)
            elif controls.consume("back"):
                self.close_editor(save=False)
            return
        choice = self.menu.update(controls)
        if choice == "back" or controls.consume("back"):
            self.services.flow.go("Ship")
        elif choice == "baselines":
            self.open_baselines()
        elif choice == "calibration":
            self.services.flow.go("Calibration")
        elif choice:
            self.open_editor(choice)

    def teardown(self):
        self.menu.destroy()
