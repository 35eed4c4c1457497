"""Ready-made simulated rigs: sensors, the people in the lab, how long, and the truth at every frame.

- `walk_through` — reference 5.4.4.2 ("Increasing the volume"): three depth sensors side by side, 2.5 m apart at
  1.3 m height, level, looking along lab +x from x = 0 (y = -2.5, 0, 2.5: ``kinect_1`` .. ``kinect_3``), each its
  own node as in Fig. 5.2 c); the subject walks along them at 2.2–2.6 m, from outside the first sensor's view to
  beyond the last, so they are handed over twice (the overlap at their range is about 0.5–1 m, 5.4.4.2: "about
  half-a-meter"). Walking past, each sensor sees them from the side: the far arm and leg are inferred, as
  5.4.4.2 reports; ``facing_sensors=True`` has them face the sensors and step sideways instead, the case
  5.4.4.2 found to work "very well". ``bystander=True`` adds a therapist walking the other way nearer the
  sensors (at 1.5–1.8 m), who passes between the sensors and the subject and is lost and re-acquired at the gaps
  between the views (at that range the views barely meet, and the feet are below them).
- `room_to_room` — 5.4.4.2 ("Extending from room to room", Fig. 5.8): room A (two sensors side by side, node
  ``room_a``) and, through a 1 m door in the wall at y = 2.5, room B with one sensor orthogonal to them (node
  ``room_b``); the subject walks from room A through the door into room B. Walls hide what is behind them.
- `wide_area_lab` — the three sensors of `walk_through` watching the game's patient (`LabPatient`, driven by a
  `BodyState`) on a treadmill 2.6 m from the sensors, facing them, in the overlap of ``kinect_2`` and
  ``kinect_3`` (y = 1.25: 5.4.4.1's Fig. 5.6, where each arm reaching sideways is seen by one sensor only and the
  merge completes the pose); optionally the therapist walking past. ``patient_script`` moves the patient (arms,
  head, walking) for the frames' truth; a rig drives it from the game's ``body.state`` instead.

Each returns a `Scenario`: ``sensors`` (`SimulatedDepthSensor`, with ``to_spec`` for a cell process), ``cameras``
(`SimulatedRgbCamera`: each sensor's colour camera, 1280×720 at 84° like the Kinect v2's; with ``rgb_ring=n`` a
ring of n cameras around the subject for triangulation), ``world``,
``duration_s``, ``rate_hz``, ``nodes`` ({node: [sensor names]}), who the subject is, and the truth: `truth_at`
(time) and `truth_m` (frames, people, J, 3) over `times_s`. `Scenario.run` steps every sensor through every frame.

What `walk_through` gives with the bystander, over the tuning seeds: each hand-over has 0.3–0.9 s (mean 0.6 s)
in which both sensors track the subject; of the subject's Kinect joints 64 % are tracked, 21 % inferred, 15 % not
tracked (the limbs beyond a view's edge, the face turned away); tracked joints err by 2.6 cm on average, inferred
ones by 14 cm; in half of the runs the therapist passing in front makes the middle sensor lose the subject, who
comes back under a new track id.

**Seeds.** `TUNING_SEEDS` (0–7) are for tuning fusers, filters and thresholds; `REPORT_SEEDS` (100–119) are for the
figures reported in the docs and benchmarks and must not be tuned on. A seed fixes the subject's body, speed,
distance and direction, the bystander's timing, and every sensor's noise.

>>> scenario = walk_through(0)
>>> [s.name for s in scenario.sensors], scenario.nodes["node_2"]
(['kinect_1', 'kinect_2', 'kinect_3'], ['kinect_2'])
>>> round(scenario.duration_s) > 6, scenario.truth_m.shape[1:]
(True, (1, 27, 3))
>>> seen = {name: 0 for name in scenario.nodes}
>>> for frame in scenario.run():
...     for node, sensors in scenario.nodes.items():
...         seen[node] += any(frame.messages[s].people for s in sensors)
>>> all(count > 30 for count in seen.values())        # every sensor had the subject for over a second
True
>>> set(TUNING_SEEDS) & set(REPORT_SEEDS)
set()
"""
from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from mocap.markerless.pose import PoseMessage
from mocap.markerless.simulate.depth_sensor import SensorPose, SimulatedDepthSensor
from mocap.markerless.simulate.occlusion import Wall
from mocap.markerless.simulate.rgb_camera import RgbFrame, SimulatedRgbCamera, camera_looking_at
from mocap.markerless.simulate.world import LabPatient, Walker, World, random_body
from mocap.simulate.live import BodyState

TUNING_SEEDS: tuple[int, ...] = tuple(range(0, 8))
REPORT_SEEDS: tuple[int, ...] = tuple(range(100, 120))
RATE_HZ = 30.0                 # the Kinect v2's frame rate
SENSOR_HEIGHT_M = 1.3          # 5.4.4.2: "an approximate height of 1.3 meters"
SENSOR_SPACING_M = 2.5         # 5.4.4.2: "2.5 meters apart"
COLOUR_HFOV_DEG = 84.1         # the Kinect v2's colour camera
SUBJECT, BYSTANDER, PATIENT = 1, 2, 0


@dataclass
class ScenarioFrame:
    frame: int
    time_s: float
    truth: dict[int, np.ndarray]                     # person id -> (J, 3) m
    messages: dict[str, PoseMessage]                 # sensor name -> its message
    images: dict[str, RgbFrame] = field(default_factory=dict)    # camera name -> 2D keypoints (with_cameras)


@dataclass
class Scenario:
    name: str
    seed: int
    sensors: list[SimulatedDepthSensor]
    world: World
    duration_s: float
    nodes: dict[str, list[str]]
    subject_id: int
    cameras: list[SimulatedRgbCamera] = field(default_factory=list)
    bystander_ids: list[int] = field(default_factory=list)
    rate_hz: float = RATE_HZ
    patient_script: Callable[[float], BodyState] | None = None
    notes: str = ""

    @property
    def times_s(self) -> np.ndarray:
        return np.arange(int(round(self.duration_s * self.rate_hz))) / self.rate_hz

    @property
    def person_ids(self) -> list[int]:
        return sorted(p.person_id for p in self.world.people)

    @property
    def sensor_positions_m(self) -> dict[str, tuple[float, float, float]]:
        """Each sensor's position as the rig believes it (lab axes): for `FilteredFuser(sensor_positions_m=...)`."""
        return {s.name: s.believed_pose.position_m for s in self.sensors}

    def sensor(self, name: str) -> SimulatedDepthSensor:
        for s in self.sensors:
            if s.name == name:
                return s
        raise KeyError(f"scenario {self.name}: no sensor {name!r} (sensors: {[s.name for s in self.sensors]})")

    def truth_at(self, time_s: float) -> dict[int, np.ndarray]:
        """Everyone's joints at ``time_s`` (the patient moved by ``patient_script`` when there is one)."""
        if self.patient_script is not None:
            self.world.set_state(self.patient_script(time_s), time_s)
        return self.world.truth(time_s)

    @cached_property
    def truth_m(self) -> np.ndarray:
        """(frames, people, J, 3): everyone's joints at every frame of `times_s` (people in `person_ids` order)."""
        ids = self.person_ids
        return np.stack([np.stack([truth[i] for i in ids]) for truth in map(self.truth_at, self.times_s)])

    def run(self, with_cameras: bool = False) -> Iterator[ScenarioFrame]:
        """Every frame: the truth and each sensor's message (and each camera's keypoints), from a fresh start."""
        for s in self.sensors:
            s.reset()
        for c in self.cameras:
            c.reset()
        for k, time_s in enumerate(self.times_s):
            truth = self.truth_at(float(time_s))
            messages = {s.name: s.observe(float(time_s), truth) for s in self.sensors}
            images = {c.name: c.observe(float(time_s), truth) for c in self.cameras} if with_cameras else {}
            yield ScenarioFrame(k, float(time_s), truth, messages, images)


def three_sensors(seed: int, **sensor_options: Any) -> list[SimulatedDepthSensor]:
    """5.4.4.2's sensors: side by side along y, 2.5 m apart, 1.3 m high, level, looking along +x."""
    return [SimulatedDepthSensor(f"kinect_{k + 1}", SensorPose((0.0, (k - 1) * SENSOR_SPACING_M, SENSOR_HEIGHT_M)),
                                 seed=1000 * seed + k + 1, **sensor_options) for k in range(3)]


def colour_cameras(sensors: list[SimulatedDepthSensor], seed: int) -> list[SimulatedRgbCamera]:
    """Each depth sensor's colour camera, beside it (5 cm to its left) and looking the same way."""
    cameras = []
    for k, sensor in enumerate(sensors):
        rotation = sensor.pose.rotation()
        eye = np.asarray(sensor.pose.position_m) + 0.05 * rotation[:, 1]
        camera = camera_looking_at(sensor.name.replace("kinect", "colour"), eye, eye + rotation[:, 0],
                                   hfov_deg=COLOUR_HFOV_DEG)
        cameras.append(SimulatedRgbCamera(camera, seed=1000 * seed + 100 + k))
    return cameras


def ring_of_cameras(seed: int, centre_m: tuple[float, float], count: int = 4, radius_m: float = 3.0,
                    height_m: float = 1.8, width: int = 1280, height: int = 720, hfov_deg: float = 70.0
                    ) -> list[SimulatedRgbCamera]:
    """``count`` RGB cameras on a circle around ``centre_m`` (x, y), looking at it from ``height_m`` towards 1 m
    above the floor, the first on the sensors' side (-x): a Pose2Sim-style rig for triangulation."""
    cameras = []
    for k in range(count):
        angle = np.pi + 2 * np.pi * k / count
        eye = (centre_m[0] + radius_m * np.cos(angle), centre_m[1] + radius_m * np.sin(angle), height_m)
        camera = camera_looking_at(f"rgb_{k + 1}", eye, (centre_m[0], centre_m[1], 1.0), width, height, hfov_deg)
        cameras.append(SimulatedRgbCamera(camera, seed=1000 * seed + 200 + k))
    return cameras


def walk_through(seed: int, bystander: bool = False, rgb_ring: int = 0, facing_sensors: bool = False,
                 **sensor_options: Any) -> Scenario:
    """The 5.4.4.2 walk-through past three sensors (see the module docstring); ``sensor_options`` go to every
    `SimulatedDepthSensor` (``joint_set``, ``noise``, ``frame`` ...). ``rgb_ring`` > 0: that many RGB cameras
    around the middle of the walk (`ring_of_cameras`, 4.5 m out) instead of the sensors' colour cameras.
    ``facing_sensors``: the subject faces the sensors and steps sideways (2–3 km/h), 5.4.4.2's good case."""
    rng = np.random.default_rng([seed, 5442])
    distance = float(rng.uniform(2.2, 2.6))
    speed = float(rng.uniform(3.5, 4.8))
    direction = 1.0 if rng.random() < 0.5 else -1.0
    end = 4.6                        # beyond the outer sensors' views at the subject's distance
    if facing_sensors:
        speed = float(rng.uniform(2.0, 3.0))
    subject = Walker(SUBJECT, random_body(rng), [(distance, -direction * end), (distance, direction * end)],
                     speed, start_s=0.5, facing_deg=180.0 if facing_sensors else None)
    people: list[Any] = [subject]
    notes = (f"subject at {distance:.2f} m, {speed:.1f} km/h, {'side-stepping' if facing_sensors else 'walking'} "
             f"{'+y' if direction > 0 else '-y'}")
    if bystander:
        near = float(rng.uniform(1.5, 1.8))
        other = Walker(BYSTANDER, random_body(rng), [(near, direction * end), (near, -direction * end)],
                       float(rng.uniform(3.8, 5.0)), start_s=float(rng.uniform(0.0, 1.5)), role="bystander")
        people.append(other)
        notes += f"; a therapist walking the other way at {near:.2f} m"
    sensors = three_sensors(seed, **sensor_options)
    duration = max(p.end_s for p in people) + 0.5
    cameras = ring_of_cameras(seed, (distance, 0.0), rgb_ring, radius_m=4.5) if rgb_ring else \
        colour_cameras(sensors, seed)
    return Scenario("walk_through", seed, sensors, World(people), duration,
                    {f"node_{k + 1}": [s.name] for k, s in enumerate(sensors)}, SUBJECT,
                    cameras, [BYSTANDER] if bystander else [], notes=notes)


ROOM_A_WALLS = (Wall((0.0, 2.5), (2.5, 2.5)), Wall((3.5, 2.5), (4.5, 2.5)))    # the door: x 2.5 .. 3.5


def room_to_room(seed: int, **sensor_options: Any) -> Scenario:
    """Two rooms, a node each: the subject walks from room A through the door into room B (module docstring)."""
    rng = np.random.default_rng([seed, 5443])
    speed = float(rng.uniform(3.5, 4.8))
    door_x = float(rng.uniform(2.8, 3.2))
    start = (float(rng.uniform(2.0, 2.6)), float(rng.uniform(-1.5, -0.8)))
    path = [start, (door_x, 1.4), (door_x, 3.0), (door_x + float(rng.uniform(-0.3, 0.3)), 4.4)]
    subject = Walker(SUBJECT, random_body(rng), path, speed, start_s=0.5)
    options = dict(sensor_options)
    walls = options.pop("walls", ROOM_A_WALLS)
    sensors = [
        SimulatedDepthSensor("kinect_a1", SensorPose((0.0, -1.25, SENSOR_HEIGHT_M)), seed=1000 * seed + 1,
                             walls=walls, **options),
        SimulatedDepthSensor("kinect_a2", SensorPose((0.0, 1.25, SENSOR_HEIGHT_M)), seed=1000 * seed + 2,
                             walls=walls, **options),
        # Outside the door, orthogonal to the other two (Fig. 5.8), looking back along -y towards the door.
        SimulatedDepthSensor("kinect_b1", SensorPose((3.0, 6.5, SENSOR_HEIGHT_M), yaw_deg=-90.0),
                             seed=1000 * seed + 3, walls=walls, **options),
    ]
    return Scenario("room_to_room", seed, sensors, World([subject]), subject.end_s + 0.5,
                    {"room_a": ["kinect_a1", "kinect_a2"], "room_b": ["kinect_b1"]}, SUBJECT,
                    colour_cameras(sensors, seed), notes=f"door at x = {door_x:.2f} m, {speed:.1f} km/h")


PATIENT_RAMP_S = 1.5


def patient_script(time_s: float) -> BodyState:
    """A short session for `wide_area_lab`'s truth: standing, reaching left, right and both up, head turns, then
    walking on the treadmill (a rig moves the patient from the game's ``body.state`` instead)."""
    t = time_s % 20.0
    state = BodyState()
    if t < 6.0:
        lift = float(np.sin(np.pi * (t % 2.0) / 2.0) ** 2) * 170.0
        side = ("left", "right", "both")[int(t // 2.0)]
        state.elevation_deg = {"left": lift if side in ("left", "both") else 0.0,
                               "right": lift if side in ("right", "both") else 0.0}
    elif t < 12.0:
        state.head_deg = {"flexion": 0.0, "lateral": 0.0, "rotation": 60.0 * float(np.sin(2 * np.pi * (t - 6) / 3))}
    else:
        # the belt speeds up over 1.5 s and slows down over the last second (a step to 3 km/h would put the legs
        # from standing to mid-stride in one frame: the truth's ankle jumped 29 cm)
        state.speed_kmh = 3.0 * min(1.0, (t - 12.0) / PATIENT_RAMP_S, (20.0 - t) / 1.0)
    return state


def wide_area_lab(seed: int, bystander: bool = False, patient_seed: int = 23,
                  patient_position_m: tuple[float, float] = (2.6, 0.5 * SENSOR_SPACING_M), rgb_ring: int = 0,
                  **sensor_options: Any) -> Scenario:
    """The game's patient on a treadmill before 5.4.4.2's three sensors (module docstring); ``patient_seed`` is
    the `LiveSubject`'s (23: the default rig's simulated patient); ``rgb_ring`` > 0: that many RGB cameras around
    the patient (`ring_of_cameras`) instead of the sensors' colour cameras."""
    rng = np.random.default_rng([seed, 5444])
    patient = LabPatient(PATIENT, seed=patient_seed, position_m=patient_position_m, heading_deg=180.0)
    people: list[Any] = [patient]
    if bystander:
        near = float(rng.uniform(1.5, 1.8))
        people.append(Walker(BYSTANDER, random_body(rng), [(near, 4.6), (near, -4.6)], float(rng.uniform(3.8, 5.0)),
                             start_s=float(rng.uniform(1.0, 4.0)), role="bystander"))
    sensors = three_sensors(seed, **sensor_options)
    cameras = ring_of_cameras(seed, patient_position_m, rgb_ring) if rgb_ring else colour_cameras(sensors, seed)
    return Scenario("wide_area_lab", seed, sensors, World(people), 20.0,
                    {f"node_{k + 1}": [s.name] for k, s in enumerate(sensors)}, PATIENT,
                    cameras, [BYSTANDER] if bystander else [], patient_script=patient_script,
                    notes=f"the patient at {patient_position_m} m, facing the sensors")


CALIBRATION_BODY_M = (0.05, 1.0, 1.8)     # heights (feet, hips, head) that must all be in a view
CALIBRATION_MARGIN_M = 0.35               # and this far inside its side edges (a swinging arm, the shoulders)


def overlap_m(a: SimulatedDepthSensor, b: SimulatedDepthSensor, step_m: float = 0.1,
              margin_m: float = CALIBRATION_MARGIN_M) -> np.ndarray:
    """(N, 2) floor points (x, y) where a person standing is whole in both sensors' views (feet to head, arms'
    width inside the side edges, within range less half a metre): where a calibration walk must stay."""
    eyes = np.array([a.pose.position_m, b.pose.position_m])
    lo, hi = eyes[:, :2].min(axis=0) - 5.0, eyes[:, :2].max(axis=0) + 5.0
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], step_m), np.arange(lo[1], hi[1], step_m), indexing="ij")
    floor = np.stack([gx.ravel(), gy.ravel()], axis=1)
    ok = np.ones(len(floor), dtype=bool)
    for sensor in (a, b):
        rotation, eye = sensor.pose.rotation(), np.asarray(sensor.pose.position_m, dtype=float)
        tan_h, tan_v = (np.tan(np.radians(f / 2)) for f in sensor.fov_deg)
        for height in CALIBRATION_BODY_M:
            local = (np.column_stack([floor, np.full(len(floor), height)]) - eye) @ rotation
            depth = local[:, 0]
            ok &= ((depth > sensor.range_m[0]) & (np.linalg.norm(local, axis=1) < sensor.range_m[1] - 0.5)
                   & (np.abs(local[:, 1]) + margin_m < depth * tan_h) & (np.abs(local[:, 2]) < depth * tan_v))
    return floor[ok]


def figure_eight_m(region_m: np.ndarray, loops: int, points_per_loop: int = 96) -> np.ndarray:
    """Waypoints of ``loops`` figure-eights (a lemniscate, both turning directions) filling the middle of a floor
    region ((N, 2) points): its long axis along the region's, each lobe as wide as the region allows."""
    centre = region_m.mean(axis=0)
    spread = region_m - centre
    _, _, axes = np.linalg.svd(spread, full_matrices=False)
    along, across = spread @ axes[0], spread @ axes[1]
    # the largest lemniscate of Gerono inside the region (scaled to 80 % of its half extents: the turns cut in)
    half_long = 0.8 * min(-along.min(), along.max())
    half_wide = 0.8 * min(-across.min(), across.max())
    phase = np.linspace(0.0, 2 * np.pi * loops, loops * points_per_loop + 1)
    u, v = half_long * np.sin(phase), half_wide * np.sin(phase) * np.cos(phase) * 2
    return np.asarray(centre + np.outer(u, axes[0]) + np.outer(v, axes[1]))


def calibration_walk(seed: int, sensors: list[SimulatedDepthSensor] | None = None, seconds_per_pair: float = 24.0,
                     speed_kmh: float | None = None, **sensor_options: Any) -> Scenario:
    """The extrinsic calibration procedure from a person walking (5.4.1 without a board), for each neighbouring
    pair of ``sensors`` in turn (default: `walk_through`'s three, in their own frames, ``frame="sensor"``):

    1. Mark the floor area where a person is whole in both views of the pair (`overlap_m`: the feet and head in
       view, half a metre inside the far range; with sensors 2.5 m apart at 1.3 m, about 2.6-4 m out, a metre or
       two wide): tape its corners.
    2. One person (nobody else in the views) walks slow figure-eights (2-3 km/h) over that area for
       ``seconds_per_pair`` (20-30 s), arms swinging freely, so the joints both sensors see fill a volume, turning
       both ways: the turns show each sensor the body from every side, which averages out where each sensor's
       fit places a joint on that body.
    3. Then the next pair (the person walks over to its area).

    Every sensor records throughout; `mocap.markerless.extrinsics.estimate_extrinsics` on the two recordings of a
    pair (``python -m mocap.markerless align A.csv B.csv``) gives B's frame in A's; chaining the pairs places every
    sensor in the first one's frame. ``segments`` (in ``notes``) tells when the walker was in which pair's area.
    The person's body and speed (2-3 km/h unless ``speed_kmh``) and every sensor's noise follow ``seed``.

    >>> scenario = calibration_walk(0, seconds_per_pair=8.0)
    >>> scenario.name, [s.frame for s in scenario.sensors], round(scenario.duration_s) >= 16
    ('calibration_walk', ['sensor', 'sensor', 'sensor'], True)
    >>> region = overlap_m(*scenario.sensors[:2])
    >>> bool(2.2 < region[:, 0].min() < region[:, 0].max() < 4.2), bool(-2.5 < region[:, 1].mean() < 0)
    (True, True)
    """
    rng = np.random.default_rng([seed, 541])
    if sensors is None:
        sensors = three_sensors(seed, **({"frame": "sensor"} | sensor_options))
    if len(sensors) < 2:
        raise ValueError("calibration_walk: give at least two sensors (a neighbouring pair per calibration)")
    speed = float(rng.uniform(2.0, 3.0)) if speed_kmh is None else float(speed_kmh)
    # The walk's length per pair at that pace (less the turns' slowing): figure-eights of about 4 m each.
    waypoints: list[np.ndarray] = []
    for a, b in zip(sensors, sensors[1:], strict=False):
        region = overlap_m(a, b)
        if len(region) < 10:
            raise ValueError(f"calibration_walk: sensors {a.name} and {b.name} have no floor area both see a whole "
                             f"person in; move them closer or turn them towards each other")
        probe = figure_eight_m(region, 1)
        loop_m = float(np.linalg.norm(np.diff(probe, axis=0), axis=1).sum())
        loops = max(1, int(round(seconds_per_pair * speed / 3.6 / loop_m)))
        path = figure_eight_m(region, loops)
        # nobody walks an exact curve: each run a little off the middle and out of scale
        waypoints.append(region.mean(axis=0) + (path - region.mean(axis=0)) * float(rng.uniform(0.85, 1.0))
                         + rng.normal(0.0, 0.05, 2))
    walker = Walker(SUBJECT, random_body(rng), np.vstack(waypoints).tolist(), speed, start_s=0.5)
    return Scenario("calibration_walk", seed, sensors, World([walker]), walker.end_s + 0.5,
                    {f"node_{k + 1}": [s.name] for k, s in enumerate(sensors)}, SUBJECT,
                    colour_cameras(sensors, seed), notes=f"figure-eights at {speed:.1f} km/h over "
                    f"{len(sensors) - 1} overlap(s), about {seconds_per_pair:g} s each")


SCENARIOS: dict[str, Callable[..., Scenario]] = {"walk_through": walk_through, "room_to_room": room_to_room,
                                                 "wide_area_lab": wide_area_lab,
                                                 "calibration_walk": calibration_walk}


def build(name: str, seed: int, **options: Any) -> Scenario:
    """A scenario by name (a rig file's ``scenario:``), with its options; unknown names are refused clearly."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown simulated scenario {name!r}; choose from {', '.join(sorted(SCENARIOS))}")
    return SCENARIOS[name](seed, **options)


def describe(scenario: Scenario) -> Mapping[str, Any]:
    """A plain summary (for logs and the bench's JSON)."""
    return {"name": scenario.name, "seed": scenario.seed, "duration_s": round(scenario.duration_s, 3),
            "rate_hz": scenario.rate_hz, "nodes": scenario.nodes, "subject": scenario.subject_id,
            "bystanders": scenario.bystander_ids, "sensors": [s.to_spec()["pose"] for s in scenario.sensors],
            "notes": scenario.notes}
