"""The Configure screen's baselines and goals: a table of every movement parameter, measured or typed.

One row per parameter (`profiles.parameters.PARAMETERS`): the baseline, the goal, the goal percentage (how far
above the baseline the goal follows it) and the minimum difference (how much better a session must be to become
the new baseline). Keys, as the hint lines on screen say:

- Up/Down pick the parameter; Left/Right move its goal by 2 % of the baseline; Enter measures it (the avatar
  demonstrates, the patient imitates: `game.measurement`); Esc goes back to the Configure menu.
- G, P, M type the goal, the goal percentage or the minimum difference: digits and a decimal point (a minus for
  a percentage below the baseline), Backspace deletes, Enter keeps the value, Esc cancels. A value that is not
  a number or lies outside the parameter's range (`scenes.configure_fields.limits`) is refused with the reason on
  screen and nothing is stored; a kept one goes into the profile and its history as "typed by the therapist",
  and the profile is saved.
"""
from __future__ import annotations

from typing import Any

from game.hud import GREEN, GREY, HIGHLIGHT, WHITE, YELLOW, destroy_widgets
from game.measurement import DEMO_S, MEASURE_S, Measurement, demo_pose
from profiles.parameters import PARAMETERS, goal_from_baseline
from scenes.configure_fields import SIGNED_CHARS, Field, FieldError, limits, unit_text, with_unit

GOAL_STEP_PERCENT = 2.0     # Left/Right move the goal by this share of the baseline
TYPED = "typed by the therapist"
ERROR = (1.0, 0.45, 0.4, 1)             # light red: readable on the dark panel
ROW_BAND = (0.16, 0.26, 0.42, 0.95)     # behind the chosen row
EDIT_BOX = (1.0, 0.9, 0.25, 1)          # behind the cell being typed into
PANEL_TOP = 0.66
ROW_TEXT = 0.08
ROW_STEP = 0.1
FIRST_ROW_Y = 0.34
BAND = (-0.032, 0.078)                  # a row's band, from its text's baseline

#: typed field -> (key that opens it, what the screen calls it)
KINDS = {"goal": ("g", "Goal"), "percent": ("p", "Goal %"), "min_difference": ("m", "Minimum difference")}
OPENERS = {key: kind for kind, (key, _) in KINDS.items()}
HINT_TABLE = ("Up/Down movement    Enter measure    Left/Right goal ±2 %    Esc back",
              "Type a value:   G goal    P goal %    M minimum difference")
HINT_TYPING = ("Digits and . to type    Backspace delete",
               "Enter keep    Esc cancel")


DESIGN_ASPECT = 16 / 9     # the full-width tables are laid out for this width; a narrower screen shrinks them


def fit_to_screen(root, aspect: float) -> float:
    """Lay a full-width panel out for at least :data:`DESIGN_ASPECT`: on a narrower screen (4:3, 16:10) the panel
    under ``root`` shrinks as a whole, its top kept in place, rather than its columns running into each other.
    Returns the aspect to lay it out for."""
    layout = max(aspect, DESIGN_ASPECT)
    scale = aspect / layout
    root.setScale(scale)
    root.setZ(PANEL_TOP * (1 - scale))
    return layout


def move_row(controls, row: int, count: int) -> int:
    """Up/Down through a list of ``count`` rows, wrapping around."""
    if controls.consume("up"):
        row = (row - 1) % count
    if controls.consume("down"):
        row = (row + 1) % count
    return row


def field_unit(name: str, kind: str) -> str:
    return "%" if kind == "percent" else PARAMETERS[name].unit


def current(profile, name: str, kind: str) -> float:
    """What the profile holds now for the typed field ``kind`` of parameter ``name``."""
    if kind == "goal":
        return profile.goal(name)
    if kind == "percent":
        return profile.goal_percent.get(name, PARAMETERS[name].goal_percent)
    return profile.threshold(name)


def store_typed(profile, name: str, kind: str, value: float) -> str:
    """Keep a typed value in the profile, logged in its history; returns the sentence the screen shows."""
    label = PARAMETERS[name].label
    if kind == "goal":
        profile.set_goal(name, value, why=TYPED)
        return f"Saved: the goal of {label} is {with_unit(profile.goals[name], PARAMETERS[name].unit)}"
    if kind == "percent":
        old = profile.goal_percent.get(name)
        profile.goal_percent[name] = round(float(value), 3)
        profile.log(f"goal_percent.{name}", old, profile.goal_percent[name], TYPED)
        # The percentage says where the goal sits: apply it now, as a new baseline would.
        goal = goal_from_baseline(name, profile.baseline(name), profile.goal_percent[name])
        profile.set_goal(name, goal, why=f"computed from the baseline at the {value:g} % {TYPED}")
        return (f"Saved: the goal of {label} follows the baseline by {value:g} %; "
                f"it is now {with_unit(goal, PARAMETERS[name].unit)}")
    if kind == "min_difference":
        old = profile.min_difference.get(name)
        profile.min_difference[name] = round(float(value), 3)
        profile.log(f"min_difference.{name}", old, profile.min_difference[name], TYPED)
        return (f"Saved: a session must beat the baseline of {label} by more than "
                f"{with_unit(profile.min_difference[name], PARAMETERS[name].unit)} to replace it")
    raise KeyError(f"no typed field {kind!r}; use {sorted(KINDS)}")


class GoalsPanel:
    """The table, its typed fields and the measuring of a baseline; ``scene`` is the `ConfigureScene`."""

    def __init__(self, scene) -> None:
        self.scene = scene
        services, hud = scene.services, scene.hud
        self.services = services
        self.keys = list(PARAMETERS)
        self.row = 0
        self.measuring: Measurement | None = None
        self.measure_s = 0.0
        self.typing: tuple[str, Field] | None = None     # (kind, field) while a value is typed
        self.root = hud.root.attachNewNode("baselines")
        a = fit_to_screen(self.root, services.aspect)
        left, right = -a + 0.13, a - 0.13
        width = right - left
        hud.panel(-a + 0.08, a - 0.08, -0.95, PANEL_TOP, parent=self.root)
        hud.text("Baselines and goals", (left, 0.55), fg=YELLOW, align="left", parent=self.root)
        # Columns: the movement's name from the left edge, the numbers right-aligned so their digits line up.
        self.columns: list[tuple[str, str, float, str]] = [
            ("label", "Movement", left + 0.04, "left"), ("baseline", "Baseline", left + 0.58 * width, "right"),
            ("goal", "Goal", left + 0.75 * width, "right"), ("percent", "Goal %", left + 0.87 * width, "right"),
            ("min_difference", "Min. diff.", right, "right")]
        for _, header, x, align in self.columns:
            hud.text(header, (x, 0.45), fg=GREY, align=align, scale=0.07, parent=self.root)
        self.band = hud.panel(left - 0.02, right + 0.02, *BAND, colour=ROW_BAND, parent=self.root)
        self.edit_box = hud.panel(0, 0.1, *BAND, colour=EDIT_BOX, parent=self.root)
        self.edit_box.hide()
        self.cells: list[dict[str, Any]] = []
        for i in range(len(self.keys)):
            y = FIRST_ROW_Y - ROW_STEP * i
            self.cells.append({column: hud.text("", (x, y), align=align, scale=ROW_TEXT, parent=self.root)
                               for column, _, x, align in self.columns})
        self.prompt = hud.text("", (left, -0.5), fg=YELLOW, align="left", scale=0.08, parent=self.root)
        self.measure_text = hud.text("", (left, -0.62), align="left", scale=0.072, fg=WHITE,
                                     wordwrap=width / 0.072, parent=self.root)
        self.hints = [hud.text(line, (left, y), align="left", fg=GREY, scale=0.068, parent=self.root)
                      for line, y in zip(HINT_TABLE, (-0.8, -0.89), strict=True)]
        self.paint()

    # --- drawing -----------------------------------------------------------------------------------------------
    def paint(self) -> None:
        profile = self.services.profile
        for i, name in enumerate(self.keys):
            p = PARAMETERS[name]
            measured = name in profile.baselines
            texts = {"label": p.label,
                     "baseline": with_unit(profile.baseline(name), p.unit) + ("" if measured else " (default)"),
                     "goal": with_unit(float(f"{profile.goal(name):.4g}"), p.unit),   # 121.4°, not 121.44°
                     "percent": f"{current(profile, name, 'percent'):g} %",
                     "min_difference": with_unit(profile.threshold(name), p.unit)}
            chosen = i == self.row
            for column, cell in self.cells[i].items():
                cell.setText(texts[column])
                colour = HIGHLIGHT if chosen else WHITE
                if column == "baseline" and not measured:
                    colour = GREY if not chosen else HIGHLIGHT
                cell["fg"] = colour
        y = FIRST_ROW_Y - ROW_STEP * self.row
        self.band.setZ(y)
        if self.typing is None:
            self.edit_box.hide()
            self.prompt.setText("")
            return
        kind, field = self.typing
        cell = self.cells[self.row][kind]
        cell["fg"] = (0, 0, 0, 1)
        cell.setText(field.text + "_")
        x = next(x for column, _, x, _ in self.columns if column == kind)
        self.edit_box["frameSize"] = (x - 0.38, x + 0.03, y + BAND[0], y + BAND[1])
        self.edit_box.show()
        name = self.keys[self.row]
        low, high = limits(name, kind)
        unit = field_unit(name, kind)
        shown = unit_text(unit)
        self.prompt.setText(f"{KINDS[kind][1]}, {PARAMETERS[name].label}: {field.text}_{'' if shown == '°' else ' '}"
                            f"{shown}   ({low:g} to {with_unit(high, unit)})")

    def _say(self, text: str, colour=WHITE) -> None:
        self.measure_text.setText(text)
        self.measure_text["fg"] = colour

    def _set_hints(self, lines) -> None:
        for hint, line in zip(self.hints, lines, strict=True):
            hint.setText(line)

    # --- typing -----------------------------------------------------------------------------------------------
    def _start_typing(self, kind: str) -> None:
        self.typing = (kind, Field(allowed=SIGNED_CHARS if kind == "percent" else "0123456789."))
        name = self.keys[self.row]
        self._say(f"Now {with_unit(current(self.services.profile, name, kind), field_unit(name, kind))}. "
                  f"Type the new {KINDS[kind][1].lower()}.", GREY)
        self._set_hints(HINT_TYPING)

    def _stop_typing(self) -> None:
        self.typing = None
        self._set_hints(HINT_TABLE)

    def _update_typing(self, typed: list[str]) -> None:
        controls = self.services.controls
        kind, field = self.typing
        for key in typed:
            field.type(key)
        for action in ("up", "down", "left", "right"):    # the table stays put while a value is typed
            controls.consume(action)
        if controls.consume("back"):
            self._stop_typing()
            self._say("Cancelled: nothing was changed.", GREY)
        elif controls.consume("select"):
            name = self.keys[self.row]
            low, high = limits(name, kind)
            what = f"The {KINDS[kind][1].lower()} of {PARAMETERS[name].label}"
            try:
                value = field.number(low, high, what, field_unit(name, kind))
            except FieldError as exc:
                self._say(str(exc), ERROR)      # the field stays open with what was typed, to correct it
                return
            message = store_typed(self.services.profile, name, kind, value)
            self.services.save_profile()
            self.services.session.event("configuration", parameter=name, field=kind, value=value, typed=True)
            self.services.audio.play("collect")
            self._stop_typing()
            self._say(message, GREEN)

    # --- measuring ---------------------------------------------------------------------------------------------
    def _start_measuring(self) -> None:
        self.measuring = Measurement(self.keys[self.row])
        self.measure_s = 0.0
        self.scene.show_measuring(True)

    def _update_measuring(self, dt_s: float) -> None:
        services, m, scene = self.services, self.measuring, self.scene
        controls = services.controls
        self.measure_s += dt_s
        label, unit = PARAMETERS[m.parameter].label, PARAMETERS[m.parameter].unit
        if self.measure_s < DEMO_S:
            scene.avatar.apply_pose(demo_pose(m.demo, self.measure_s))
            scene.measure_big.setText(f"{label}: watch the avatar.\n{m.instruction}.")
            return
        if self.measure_s < DEMO_S + MEASURE_S:
            scene.avatar.apply_pose(demo_pose(m.demo, self.measure_s))
            m.add(*(services.bus.value(s) for s in m.signals), time_s=self.measure_s)   # walking: weighted by time
            value = m.result()
            left = DEMO_S + MEASURE_S - self.measure_s
            scene.measure_big.setText(f"Now you: {m.instruction.lower()}.\nMeasuring {left:.0f} s ... "
                                      f"{'-' if value is None else with_unit(value, unit)}")
            return
        scene.avatar.apply_pose({k: (0, 0, 0) for k in ("upper_arm_l", "upper_arm_r", "head", "thigh_l", "thigh_r")})
        value = m.result()
        if value is None:
            scene.measure_big.setText(f"{label}: no signal arrived.\nR repeats, Esc goes back.")
        else:
            scene.measure_big.setText(f"{label}: measured {with_unit(value, unit)}.\n"
                                      "Enter keep as baseline   G keep as goal   R repeat   Esc back")
        if controls.consume("repeat"):
            self._start_measuring()
        elif value is not None and controls.consume("select"):
            self._keep(m.parameter, value, as_goal=False)
        elif value is not None and controls.consume("goal"):
            self._keep(m.parameter, value, as_goal=True)
        elif controls.consume("back"):
            self.measuring = None
            scene.show_measuring(False)
            self._say("")

    def _keep(self, parameter: str, value: float, as_goal: bool) -> None:
        services = self.services
        profile = services.profile
        if as_goal:
            profile.set_goal(parameter, value, why="captured on the ship, the therapist assisting")
        else:
            profile.set_baseline(parameter, value, why="measured on the ship")
            if parameter in profile.goals:   # a new baseline moves the goal by its percentage too
                profile.set_goal(parameter, goal_from_baseline(parameter, value, profile.goal_percent.get(parameter)),
                                 why="computed from the new baseline")
        services.save_profile()
        services.session.event("configuration", parameter=parameter, value=value, as_goal=as_goal)
        services.audio.play("collect")
        self.measuring = None
        self.scene.show_measuring(False)
        self._say(f"Saved: {PARAMETERS[parameter].label} {'goal' if as_goal else 'baseline'} "
                  f"{with_unit(value, PARAMETERS[parameter].unit)}", GREEN)
        self.paint()

    # --- the frame ---------------------------------------------------------------------------------------------
    def update(self, dt_s: float, typed: list[str]) -> bool:
        """Run one frame; False once Esc has closed the panel."""
        controls, profile = self.services.controls, self.services.profile
        if self.measuring is not None:
            self._update_measuring(dt_s)
            return True
        if self.typing is not None:
            self._update_typing(typed)
            self.paint()
            return True
        self.row = move_row(controls, self.row, len(self.keys))
        for action, direction in (("left", -1), ("right", 1)):
            if controls.consume(action):
                key = self.keys[self.row]
                step = profile.baseline(key) * GOAL_STEP_PERCENT / 100.0
                profile.set_goal(key, max(0.0, profile.goal(key) + direction * step), why="corrected by the therapist")
                self.services.save_profile()
        opener = next((i for i, key in enumerate(typed) if key in OPENERS), None)
        if opener is not None:
            self._start_typing(OPENERS[typed[opener]])
            self._update_typing(typed[opener + 1:])      # what was typed in the same frame goes into the field
        elif controls.consume("select"):
            self._start_measuring()
        elif controls.consume("back"):
            self.close()
            return False
        self.paint()
        return True

    def close(self) -> None:
        if self.measuring is not None:
            self.scene.show_measuring(False)
            self.measuring = None
        destroy_widgets(self.root)     # its panels: removing the node leaves them in DirectGUI's registry
        self.root.removeNode()
