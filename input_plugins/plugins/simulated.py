"""The simulated patient as a node: the default rig's body, driven by keyboard input or the autopilot.

Rig snippet::

    - type: simulated_patient
      rate_hz: 60          # body samples per second
      autopilot: false     # true: the scripted patient of --autoplay moves the body
      publish_body: true   # false: a simulated tracker (simulated_markers) sees the body instead
      inputs:
        - type: keyboard
"""
from __future__ import annotations

from typing import Any

from input_plugins.autopilot import Autopilot
from input_plugins.catalogue import unit_of
from input_plugins.node import Context, Filter, Param
from input_plugins.sample import Sample
from input_plugins.simulated_patient import SimulatedPatient

BODY_SIGNALS = ("gait.", "reach.", "hand.", "head.", "shoulder.", "pose")


class _Emitter:
    """Looks like a bus to the simulated patient; turns each publish into a sample downstream."""

    def __init__(self, node: SimulatedPatientNode) -> None:
        self.node = node
        self.clock = node.context.clock
        self._latest: dict[str, Any] = {}

    def publish(self, name: str, value: Any, unit: str | None = None, time_s: float | None = None) -> None:
        self._latest[name] = value
        if name == "body.state" and self.node.config["publish_body"]:
            return                       # only a simulated tracker wants it
        if name.startswith(BODY_SIGNALS) and not self.node.config["publish_body"]:
            # The body is seen through the simulated tracker instead: these are the truth, kept aside.
            self.node.emit(Sample(self.clock() if time_s is None else time_s, f"sim.{name}", value,
                                  unit_of(name) if unit is None else unit))
            return
        if name.startswith("emg.") and not self.node.config["publish_emg"]:
            self.node.emit(Sample(self.clock() if time_s is None else time_s, f"sim.{name}", value, "uV"))
            return
        self.node.emit(Sample(self.clock() if time_s is None else time_s, name, value,
                              unit_of(name) if unit is None else unit))

    def value(self, name: str, default: Any = None) -> Any:
        return self._latest.get(name, default)


class SimulatedPatientNode(Filter):
    type_name = "simulated_patient"
    description = "a virtual person on a treadmill: walking, reaching, head movements, EMG, speech"
    params = {"rate_hz": Param(float, 60.0, "body samples per second"),
              "autopilot": Param(bool, False, "let the scripted patient move"),
              "seed": Param(int, 7, "noise seed"),
              "publish_emg": Param(bool, True, "publish the EMG envelopes itself (false: an emg_simulator "
                                               "and the real emg_filter make them)"),
              "publish_body": Param(bool, True, "publish gait, reach, head and pose itself (false: emit "
                                                "body.state for simulated_markers and the real tracker)")}

    def __init__(self, config: dict[str, Any] | None = None, context: Context | None = None) -> None:
        super().__init__(config, context)
        self.patient = SimulatedPatient(_Emitter(self), seed=self.config["seed"])
        self.autopilot = Autopilot(self.patient) if (self.config["autopilot"] or self.context.autopilot) else None
        self._held: frozenset[str] = frozenset()
        self._pressed: list[str] = []
        self._last_s: float | None = None

    @classmethod
    def probe(cls) -> str:
        return "simulated"

    @property
    def connected(self) -> bool:
        return self.patient.connected

    @connected.setter
    def connected(self, value: bool) -> None:
        self.patient.connected = value

    def on_sample(self, sample: Sample) -> None:
        if sample.stream == "keyboard.held":
            self._held = frozenset(sample.value)
        elif sample.stream == "keyboard.pressed":
            self._pressed.append(sample.value)

    def poll(self, now_s: float) -> None:
        if self._last_s is None:
            self._last_s = now_s
        dt_s = now_s - self._last_s
        if dt_s < 1.0 / self.config["rate_hz"] - 1e-9:
            return
        self._last_s = now_s
        dt_s = min(dt_s, 0.1)
        if self.autopilot is not None:
            self.autopilot.update(dt_s)
        else:
            pressed, self._pressed = self._pressed, []
            self.patient.update(dt_s, self._held, pressed)
