"""``markerless_root``: the root of the markerless tree (5.4.2) as one node of the game's input graph.

The rig gives the tree under ``tree:`` (nodes with ``children:``, cells with ``type:`` and their pose; see
`input_plugins.devices.markerless.tree`). The root starts its children (each a process with ``process: true``),
triggers them ``rate_hz`` times a second of the graph's clock, merges what they send with its fuser, picks the
patient among the people (`mocap.markerless.fusion.patient`: the one the therapist selected, else the one on the
treadmill; a therapist walking through never takes over) and turns the patient's joints into the game's body
signals with `mocap.markerless.body.MarkerlessBody` (the same names the marker tracker gives)::

    - type: markerless_root
      rate_hz: 30
      fuser: filtered                # thesis | filtered
      processes: true                # the default of every tree entry's `process:`
      world: patient                 # simulated cells: the simulated patient (body.state) on the treadmill
      tree:
        - cell: kinect_centre
          type: simulated_depth_sensor
          position_m: [3.0, 0.0, 1.3]
          yaw_deg: 180
      inputs:
        - type: simulated_patient    # simulated rigs only: its body.state drives the simulated world
          publish_body: false
          inputs:
            - type: keyboard

Simulated cells are triggered as ``optical_cameras`` triggers its simulated cameras: the root holds the simulated
world (`mocap.markerless.simulate.world`), poses the patient from the latest ``body.state`` at each trigger's
time, and sends every person's true joints with the trigger; each cell's process sees them through its own
simulated sensor. On a stepped clock (``--autoplay``, tests) the tree runs in lockstep: each poll waits, up to
``lockstep_s``, for the frames it triggered, so a scripted run sees the same frames on any machine.

Besides the body signals (``gait.speed_kmh``, ``hand.*.pos_m``, ``head.*``, ``reach.*``, ``mocap.pose``,
``mocap.skeleton``, ``mocap.tracking``) it emits, per merged frame:

- ``markerless.cells``: ``{cell: {"joints": {joint: [x_m, y_m, z_m, confidence]}, "age_s"}}``, the patient as each
  cell last saw them; every configured cell is there (``joints`` empty while it does not see the patient,
  ``age_s`` the age of its latest message, None before its first);
- ``markerless.fused``: ``{"joints": {...}, "person": id}`` (no ``joints`` when nobody is tracked);
- ``markerless.coverage``: ``{limb: [cell, ...]}``, the cells that see each limb with confidence ≥ 0.5;
- ``markerless.people``: how many people the fused view holds;
- ``markerless.measures``: ``{measure: None | "why not"}`` (whenever it changes, and once a second).

>>> MarkerlessRoot({"tree": [{"cell": "k1", "type": "simulated_depth_sensor", "fov_deg": 70}]})
Traceback (most recent call last):
...
input_plugins.node.NodeError: markerless_root: tree[0] (cell k1): unknown field 'fov_deg' for a ...
"""
from __future__ import annotations

import logging
import time
from collections import deque
from typing import Any

import numpy as np

from input_plugins.catalogue import unit_of
from input_plugins.clock import SteppedClock
from input_plugins.devices.markerless.cells import probe_all, truth_rows
from input_plugins.devices.markerless.tree import FUSERS, Merged, TreeNode, cells_of, parse_tree
from input_plugins.node import Context, Filter, NodeError, Param
from input_plugins.plugins.tracking import SILENT_AFTER_S, FollowsPatient
from input_plugins.sample import Sample

log = logging.getLogger(__name__)

CELLS = "markerless.cells"
FUSED = "markerless.fused"
COVERAGE = "markerless.coverage"
PEOPLE = "markerless.people"
MEASURES = "markerless.measures"
MAX_FRAMES_PER_POLL = 6          # after a stall, trigger at most this many frames at once, then skip ahead
COVERAGE_CONFIDENCE = 0.5
SAME_PERSON_M = 0.6              # a cell's person within this of the fused patient (floor plane) is the patient
MEASURES_EVERY_S = 1.0
WORLDS = ("none", "patient")
PATIENT_ID = 0
BYSTANDER_ID = 1
BYSTANDER_START_S = 5.0          # the therapist's first crossing, after the tree has settled
BYSTANDER_PAUSE_S = 5.0          # out of view between the there-and-back walks


def joints_dict(positions_m: np.ndarray, confidence: np.ndarray) -> dict[str, list[float]]:
    """{joint: [x_m, y_m, z_m, confidence]} of the joints seen (the panel's and the station's format)."""
    from mocap.markerless.joints import JOINTS
    seen = (confidence > 0) & np.isfinite(positions_m).all(axis=1)
    rows = np.column_stack([np.round(positions_m, 4), np.round(confidence, 3)])[seen].tolist()
    return dict(zip([JOINTS[k] for k in np.flatnonzero(seen)], rows, strict=True))


def floor_centre(person: Any) -> np.ndarray | None:
    """Where a person stands: the confidence-weighted mean of their seen joints on the floor plane."""
    seen = person.seen()
    if not seen.any():
        return None
    w = person.confidence[seen]
    return np.asarray(w @ person.positions_m[seen, :2] / w.sum())


def leaf_messages(messages: list[Any]) -> list[Any]:
    """The cells' messages inside a list of cell and node messages (a node's carry their children's)."""
    out = []
    for message in messages:
        out.extend(leaf_messages(message.sources) if message.sources else [message])
    return out


class Looping:
    """A scripted person whose walk (from ``start_s``, ``period_s`` long) starts again (a rig runs for hours)."""

    def __init__(self, person: Any, start_s: float, period_s: float) -> None:
        self.person, self.start_s, self.period_s = person, float(start_s), max(1e-3, float(period_s))
        self.person_id, self.role = person.person_id, person.role

    def truth_joints(self, time_s: float) -> np.ndarray:
        if time_s > self.start_s:
            time_s = self.start_s + (time_s - self.start_s) % self.period_s
        return np.asarray(self.person.truth_joints(time_s))


class MarkerlessRoot(FollowsPatient, Filter):
    type_name = "markerless_root"
    description = ("the markerless tree's root: cells and nodes (processes over loopback ZeroMQ) merged, the "
                   "patient picked and turned into the body signals (gait, reach, head, mocap.pose)")
    params = {
        "tree": Param(list, [], "nodes (node: NAME, children: [...]) and cells (cell: NAME, type: KIND, pose)",
                      required=True),
        "rate_hz": Param(float, 30.0, "frames per second the tree is triggered at"),
        "fuser": Param(str, "filtered", "the root's (and by default every node's) merge: thesis or filtered"),
        "processes": Param(bool, True, "default of every entry's `process:` (false: the whole tree here)"),
        "world": Param(str, "patient", "simulated cells: `patient` (the simulated patient, body.state) or `none`"),
        "patient_position_m": Param(list, [0.0, 0.0], "simulated world: where the treadmill puts the patient (x, y)"),
        "patient_heading_deg": Param(float, 0.0, "simulated world: the way the patient faces (0: +x)"),
        "seed": Param(int, 23, "simulated world: the subject (as simulated_markers)"),
        "bystander_path_m": Param(list, [], "simulated world: a therapist walking these floor points [[x, y], ...] "
                                            "there and back, again and again (empty: nobody else)"),
        "patient": Param(int, -1, "the patient's fused person id (-1: whoever is on the treadmill)"),
        "treadmill_m": Param(list, [0.0, 0.0, 1.0, 0.5], "the treadmill on the floor: centre x, y and half "
                                                         "length, half width (m); its person is the patient"),
        "walking_direction": Param(list, [], "treadmill direction in lab axes (default: where the patient faces)"),
        "floor_m": Param(float, 0.0, "floor height in lab coordinates"),
        "wait_s": Param(float, 0.0, "how long a frame waits for a late child (0: two frame periods)"),
        "lockstep_s": Param(float, 10.0, "stepped clock: how long a poll waits for the tree's answers"),
        "live_wait_s": Param(float, 0.003, "live: how long a poll may wait for a frame's last answers (less than "
                                           "the graph's poll period: the frame goes out now, not a poll later)"),
        "silent_s": Param(float, 2.0, "a child owing frames and silent this long is restarted (with backoff)"),
        "startup_s": Param(float, 60.0, "how long the tree's processes may take to start"),
    }

    def __init__(self, config: dict[str, Any] | None = None, context: Context | None = None) -> None:
        super().__init__(config, context)
        c = self.config
        try:
            self.tree_specs = parse_tree(c["tree"], processes=c["processes"])
        except ValueError as error:
            raise NodeError(f"markerless_root: {error}") from error
        if c["fuser"] not in FUSERS:
            raise NodeError(f"markerless_root: fuser {c['fuser']!r}; fix: one of {', '.join(FUSERS)}")
        if c["world"] not in WORLDS:
            raise NodeError(f"markerless_root: world {c['world']!r}; fix: one of {', '.join(WORLDS)}")
        if not np.isfinite(c["rate_hz"]) or c["rate_hz"] <= 0:
            raise NodeError(f"markerless_root: rate_hz {c['rate_hz']:g}; fix: the frames per second, e.g. 30")
        for key, size in (("patient_position_m", 2), ("treadmill_m", 4)):
            if len(c[key]) != size or not all(isinstance(v, int | float) for v in c[key]):
                raise NodeError(f"markerless_root: {key} {c[key]!r}; fix: {size} numbers (metres)")
        for k, point in enumerate(c["bystander_path_m"]):
            if not isinstance(point, list) or len(point) != 2 or not all(isinstance(v, int | float) for v in point):
                raise NodeError(f"markerless_root: bystander_path_m[{k}] is {point!r}; fix: [x, y] in metres")
        self.node: TreeNode | None = None
        self._latency_ms: deque[float] = deque(maxlen=36000)
        self._parts_ms: deque[tuple[float, float, float]] = deque(maxlen=36000)
        self._message_latency_ms: deque[float] = deque(maxlen=288000)

    @classmethod
    def probe(cls) -> str:
        try:
            import msgpack  # noqa: F401
            import zmq  # noqa: F401
        except ImportError as exc:
            return f"library missing: {exc.name}"
        return "; ".join(f"{kind}: {status}" for kind, status in probe_all().items())

    # --- life cycle -----------------------------------------------------------------------------------------------
    def open(self) -> None:
        self.close()
        c = self.config
        self._simulated = any(spec["type"] == "simulated_depth_sensor" for spec in cells_of(self.tree_specs))
        self.world: Any = self._build_world() if self._simulated and c["world"] == "patient" else None
        from mocap.simulate.live import BodyState
        self.state = BodyState()
        self._state_s: float | None = None
        self.node = TreeNode("root", self.tree_specs, fuser=c["fuser"], rate_hz=c["rate_hz"],
                             wait_s=c["wait_s"] or None, lockstep_s=c["lockstep_s"], silent_s=c["silent_s"],
                             startup_s=c["startup_s"])
        try:
            self.node.open()
        except (ConnectionError, ValueError) as error:
            self.node = None
            raise NodeError(str(error)) from error
        from mocap.markerless.body import MarkerlessBody
        self.body = MarkerlessBody(rate_hz=c["rate_hz"], walking_direction=c["walking_direction"] or None,
                                   floor_m=c["floor_m"])
        self.selector = self._build_selector()
        self._last_s: float | None = None
        self._world_t0 = self.context.clock()
        self._frame = 0
        self._measures: dict[str, Any] | None = None
        self._measures_s = -1e9
        self._cell_names = [spec["cell"] for spec in cells_of(self.tree_specs)]
        self._cell_s: dict[str, float] = {}          # each cell's latest message time (the graph's clock)
        self.frames_triggered = self.frames_merged = 0
        self.body_errors = 0

    def _build_world(self) -> Any:
        """The simulated lab: the patient on the treadmill (driven by body.state) and, with ``bystander_path_m``, a
        therapist walking that path there and back, from 5 s on, again and again."""
        from mocap.markerless.simulate.world import LabPatient, Walker, World, random_body
        c = self.config
        x, y = (float(v) for v in c["patient_position_m"])
        people: list[Any] = [LabPatient(PATIENT_ID, seed=c["seed"], position_m=(x, y),
                                        heading_deg=c["patient_heading_deg"])]
        path = [tuple(float(v) for v in point) for point in c["bystander_path_m"]]
        if path:
            walker = Walker(BYSTANDER_ID, random_body(np.random.default_rng(c["seed"] + 1)), path + path[-2::-1],
                            speed_kmh=4.0, start_s=BYSTANDER_START_S, role="therapist")
            people.append(Looping(walker, BYSTANDER_START_S, walker.end_s - BYSTANDER_START_S + BYSTANDER_PAUSE_S))
        return World(people)

    def _build_selector(self) -> Any:
        from mocap.markerless.fusion.patient import PatientSelector
        x, y, half_length, half_width = (float(v) for v in self.config["treadmill_m"])
        chosen = self.config["patient"]
        return PatientSelector(region_m=((x - half_length, x + half_length), (y - half_width, y + half_width)),
                               selected_id=chosen if chosen >= 0 else None)

    def close(self) -> None:
        node, self.node = self.node, None
        if node is not None:
            self._closed_stats = node.stats()
            node.close()

    # --- running --------------------------------------------------------------------------------------------------
    def poll(self, now_s: float) -> None:
        node = self.node
        if node is None:
            return
        triggered = self._trigger_due(now_s, node)
        lockstep = isinstance(self.context.clock, SteppedClock) and triggered > 0
        merged = node.pump(self.config["lockstep_s"] if lockstep else self.config["live_wait_s"])
        for frame in merged:
            self._publish(frame)

    def _people(self, time_s: float, period_s: float) -> list[dict[str, Any]]:
        if self.world is None:
            return []
        present = self._state_s is None or time_s - self._state_s <= SILENT_AFTER_S + period_s
        world_s = time_s - self._world_t0
        self.world.set_state(self.state, world_s)
        truth = self.world.truth(world_s)
        return [{"id": int(pid), "positions_m": truth_rows(positions)} for pid, positions in truth.items()
                if present or pid != PATIENT_ID]

    def _trigger_due(self, now_s: float, node: TreeNode) -> int:
        period = 1.0 / self.config["rate_hz"]
        if self._last_s is None:
            self._last_s = now_s - period
        steps = int((now_s - self._last_s) / period + 1e-9)
        stepped = isinstance(self.context.clock, SteppedClock)
        for _ in range(min(steps, MAX_FRAMES_PER_POLL)):
            self._last_s += period
            node.trigger(self._frame, self._last_s, self._people(self._last_s, period), lockstep=stepped)
            self._frame += 1
            self.frames_triggered += 1
        if steps > MAX_FRAMES_PER_POLL:
            self._last_s = now_s
        return min(steps, MAX_FRAMES_PER_POLL)

    def _publish(self, merged: Merged) -> None:
        started_s = time.monotonic()
        message = merged.message
        time_s = message.time_s
        self.frames_merged += 1
        patient = self.selector.select(time_s, message.people)
        try:
            values = self.body.update(time_s, patient)
        except Exception:            # a body-model bug must not take the sensors down with it: counted, logged once
            if not self.body_errors:
                log.exception("markerless_root: the body model failed on a frame; such frames are dropped")
            self.body_errors += 1
            self.dropped += 1
            values = {"mocap.tracking": False}
        for name, value in values.items():
            self.emit(Sample(time_s, name, value, unit_of(name)))
        cells = leaf_messages(message.sources)
        for cell in cells:
            self._cell_s[cell.cell] = max(cell.time_s, self._cell_s.get(cell.cell, -np.inf))
        views = self._patient_views(cells, patient)
        self.emit(Sample(time_s, CELLS, self._cells_value(time_s, views)))
        fused: dict[str, Any] = {"person": None if patient is None else int(patient.person_id)}
        if patient is not None:
            fused["joints"] = joints_dict(patient.positions_m, patient.confidence)
        self.emit(Sample(time_s, FUSED, fused))
        self.emit(Sample(time_s, COVERAGE, self._coverage(views, patient)))
        self.emit(Sample(time_s, PEOPLE, len(message.people)))
        # Over the last second or so (the body's running view of the joints), so one dropped frame does not flip
        # the table.
        measures = self.body.measures()
        if measures != self._measures or time_s - self._measures_s >= MEASURES_EVERY_S:
            self._measures, self._measures_s = measures, time_s
            self.emit(Sample(time_s, MEASURES, measures))
        done_s = time.monotonic()
        self._latency_ms.append((done_s - merged.origin_s) * 1000.0)
        self._message_latency_ms.extend((done_s - origin) * 1000.0 for origin in merged.origins_s)
        # Where the latency goes: the cells' spread (first to last answer), waiting to be read, the root's work.
        self._parts_ms.append(((merged.newest_s - merged.origin_s) * 1000.0, (started_s - merged.newest_s) * 1000.0,
                               (done_s - started_s) * 1000.0))

    def _cells_value(self, time_s: float, views: dict[str, tuple[Any, Any]]) -> dict[str, Any]:
        """Every configured cell: the patient's joints as it saw them (none when it does not see the patient) and
        the age of its latest message (None: nothing from it yet), so a panel shows all the rig's cells."""
        out: dict[str, Any] = {}
        for name in self._cell_names:
            last_s = self._cell_s.get(name)
            age = None if last_s is None else round(max(0.0, time_s - last_s), 4)
            view = views.get(name)
            out[name] = {"joints": {} if view is None else joints_dict(view[1].positions_m, view[1].confidence),
                         "age_s": age}
        return out

    @staticmethod
    def _patient_views(cells: list[Any], patient: Any) -> dict[str, tuple[Any, Any]]:
        """Each cell's view of the patient: its person nearest the fused patient on the floor (within 0.6 m)."""
        out: dict[str, tuple[Any, Any]] = {}
        target = floor_centre(patient) if patient is not None else None
        if target is None:
            return out
        for message in cells:
            best, best_d = None, SAME_PERSON_M
            for person in message.people:
                centre = floor_centre(person)
                if centre is not None and float(np.linalg.norm(centre - target)) < best_d:
                    best, best_d = person, float(np.linalg.norm(centre - target))
            if best is not None:
                out[message.cell] = (message, best)
        return out

    @staticmethod
    def _coverage(views: dict[str, tuple[Any, Any]], patient: Any) -> dict[str, list[str]]:
        """Which cells see each limb: at least half of the limb's joints the fused patient has, at ≥ 0.5."""
        from mocap.markerless.joints import INDEX, LIMBS
        out: dict[str, list[str]] = {}
        for limb, names in LIMBS.items():
            have = [INDEX[n] for n in names if patient is not None and patient.confidence[INDEX[n]] > 0]
            out[limb] = [cell for cell, (_, person) in views.items()
                         if have and sum(person.confidence[k] >= COVERAGE_CONFIDENCE for k in have) * 2 >= len(have)]
        return out

    def stats(self) -> dict[str, Any]:
        out = super().stats()
        tree = self.node.stats() if self.node is not None else getattr(self, "_closed_stats", {})
        latency = np.array(self._latency_ms) if self._latency_ms else np.zeros(0)
        out.update({"frames_triggered": getattr(self, "frames_triggered", 0),
                    "frames_merged": getattr(self, "frames_merged", 0), "body_errors": getattr(self, "body_errors", 0),
                    "tree": tree,
                    "latency_ms_median": round(float(np.median(latency)), 3) if len(latency) else None,
                    "latency_ms_p95": round(float(np.percentile(latency, 95)), 3) if len(latency) else None})
        if self._message_latency_ms:
            out["message_latency_ms_median"] = round(float(np.median(np.array(self._message_latency_ms))), 3)
        if self._parts_ms:
            parts = np.median(np.array(self._parts_ms), axis=0)
            out.update({"latency_parts_ms_median": {"cells_spread": round(float(parts[0]), 3),
                                                    "to_root": round(float(parts[1]), 3),
                                                    "root": round(float(parts[2]), 3)}})
        return out
