"""``markerless_root`` in the input graph: the rigs, the signals, the patient kept, the tree in lockstep."""
from __future__ import annotations

import pytest
import yaml

from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.devices.markerless.root import MarkerlessRoot
from input_plugins.node import Context, NodeError
from input_plugins.registry import PluginInfo, Registry
from input_plugins.rig import RIGS_DIR, RigError, load_rig, read_rig

MEASURES = {"gait.speed_kmh", "reach", "head.flexion", "head.lateral", "head.rotation", "trunk"}


def registry() -> Registry:
    """The installed plugins, with markerless_root whether or not its entry point is registered yet."""
    found = Registry.discover()
    if "markerless_root" not in found.types:
        found.plugins["markerless_root"] = PluginInfo("markerless_root", "test", MarkerlessRoot)
    return found


def in_process(rig: str, tmp_path, **root_options):
    """The rig with the whole tree in this process (and any root options changed), on a stepped clock."""
    doc = yaml.safe_load((RIGS_DIR / rig).read_text())
    root = doc["graph"]["inputs"][0]
    root.update(processes=False, **root_options)

    def local(entries):
        for entry in entries:
            entry["process"] = False
            local(entry.get("children", []))
    local(root["tree"])
    path = tmp_path / rig
    path.write_text(yaml.safe_dump(doc))
    clock = SteppedClock()
    graph = load_rig(path, registry(), Context(clock=clock, bus=SignalBus(clock), autopilot=True))
    return graph, clock


def run(graph, clock, seconds: float, record: dict | None = None, every=None) -> MarkerlessRoot:
    root = next(n for n in graph.nodes if n.type_name == "markerless_root")
    graph.tap(lambda s: record.setdefault(s.stream, []).append(s.value) if record is not None else None)
    for k in range(int(seconds * 60)):
        clock.advance(1 / 60)
        graph.poll()
        assert not root.lost, root.last_error
        if every is not None:
            every(k)
    return root


def test_the_rigs_load_and_their_trees_are_the_thesis_setups():
    for name in ("webcam.yaml", "wide-area-simulated.yaml", "room-to-room-simulated.yaml"):
        graph = load_rig(RIGS_DIR / name, registry(), Context(bus=SignalBus()))
        assert any(n.type_name == "markerless_root" for n in graph.nodes), name
    tree = read_rig(RIGS_DIR / "wide-area-simulated.yaml")["graph"]["inputs"][0]["tree"]
    assert [entry["type"] for entry in tree] == ["simulated_depth_sensor"] * 3
    assert all(entry["process"] for entry in tree)                  # each cell its own process
    ys = [entry["position_m"][1] for entry in tree]
    assert [round(b - a, 3) for a, b in zip(ys, ys[1:], strict=False)] == [2.5, 2.5]      # 2.5 m apart ...
    assert {entry["position_m"][2] for entry in tree} == {1.3}                           # ... at 1.3 m
    rooms = read_rig(RIGS_DIR / "room-to-room-simulated.yaml")["graph"]["inputs"][0]["tree"]
    assert [entry["node"] for entry in rooms] == ["room_a", "room_b"]


def test_a_bad_tree_in_a_rig_names_the_file_line_and_field(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("schema: 1\ngraph:\n  type: bus\n  inputs:\n    - type: markerless_root\n      tree:\n"
                    "        - cell: k1\n          type: simulated_depth_sensor\n          position_m: [1, 2]\n")
    with pytest.raises(RigError, match=r"bad.yaml:5: markerless_root: tree\[0\] \(cell k1\): position_m must be"):
        load_rig(path, registry(), Context(bus=SignalBus()))
    with pytest.raises(NodeError, match="fuser 'mean'"):
        MarkerlessRoot({"tree": [{"cell": "k", "type": "webcam"}], "fuser": "mean"})


def test_the_probe_says_which_cells_can_work_here_and_why_not():
    status = MarkerlessRoot.probe()
    assert "simulated_depth_sensor: simulated" in status and "kinect_recording: usable" in status
    assert "kinect_live: " in status
    if "kinect_live: unavailable" in status:
        assert "pyk4a" in status and "pyorbbecsdk" in status        # what is missing, and how to get it


def test_the_wide_area_rig_in_lockstep_gives_every_frame_and_the_markerless_signals(tmp_path):
    graph, clock = in_process("wide-area-simulated.yaml", tmp_path)
    graph.open()
    seen: dict = {}
    try:
        root = run(graph, clock, 3.0, seen)
        stats = root.stats()
    finally:
        graph.close()
    assert stats["frames_triggered"] == stats["frames_merged"] == 90       # 3 s at 30 Hz, none lost
    assert stats["tree"]["incomplete"] == 0
    assert seen["markerless.people"][-1] == 1
    fused = seen["markerless.fused"][-1]
    assert fused["person"] is not None and {"pelvis", "wrist_l", "ankle_r"} <= set(fused["joints"])
    cells = seen["markerless.cells"][-1]
    assert set(cells) == {"kinect_a", "kinect_b", "kinect_c"}         # every cell of the rig, for the panel ...
    assert cells["kinect_a"]["joints"] == {} and cells["kinect_a"]["age_s"] < 0.1       # ... one not seeing her
    seeing = {name for name, entry in cells.items() if entry["joints"]}
    assert seeing == {"kinect_b", "kinect_c"}              # the treadmill is where these two overlap
    assert all(cells[name]["age_s"] < 0.1 and len(cells[name]["joints"]) > 10 for name in seeing)
    coverage = seen["markerless.coverage"][-1]
    assert set(coverage) == {"head", "torso", "arm_l", "arm_r", "leg_l", "leg_r"}
    assert "kinect_a" not in sum(coverage.values(), [])
    assert set(seen["markerless.measures"][-1]) == MEASURES
    assert True in seen["mocap.tracking"]
    assert "mocap.pose" in seen and "mocap.skeleton" in seen          # the avatar's posture and skeleton


def test_a_therapist_walking_through_never_takes_the_avatar(tmp_path):
    # Crossing 1.5 m in front of the patient, between the patient and the sensors, from 5 s on.
    graph, clock = in_process("wide-area-simulated.yaml", tmp_path, bystander_path_m=[[1.5, 3.5], [1.5, -6.0]])
    graph.open()
    seen: dict = {}
    try:
        run(graph, clock, 13.0, seen)
    finally:
        graph.close()
    assert max(seen["markerless.people"]) == 2                         # the therapist was seen ...
    patients = [f["person"] for f in seen["markerless.fused"] if f["person"] is not None]
    assert len(patients) > 300 and len(set(patients)) == 1             # ... and the avatar stayed the patient's
    for fused in seen["markerless.fused"][-30:]:
        assert abs(fused["joints"]["pelvis"][1]) < 0.3                 # on the treadmill, not 1.5 m ahead


def test_an_unplugged_patient_leaves_the_cells_seeing_nobody(tmp_path):
    graph, clock = in_process("wide-area-simulated.yaml", tmp_path)
    patient = next(n for n in graph.nodes if n.type_name == "simulated_patient")
    graph.open()
    seen: dict = {}

    def unplug(k: int) -> None:
        if k == 90:
            patient.patient.connected = False              # F8: the patient's sensors are unplugged
    try:
        run(graph, clock, 3.0, seen, every=unplug)
    finally:
        graph.close()
    assert seen["markerless.people"][40] == 1
    assert seen["markerless.people"][-1] == 0 and seen["markerless.fused"][-1]["person"] is None


def test_the_room_to_room_tree_in_processes_runs_in_lockstep(tmp_path):
    clock = SteppedClock()
    graph = load_rig(RIGS_DIR / "room-to-room-simulated.yaml", registry(),
                     Context(clock=clock, bus=SignalBus(clock), autopilot=True))
    graph.open()
    seen: dict = {}
    try:
        root = run(graph, clock, 2.0, seen)
        stats = root.stats()
    finally:
        graph.close()
    assert stats["frames_triggered"] == stats["frames_merged"] == 60
    assert [c["role"] for c in stats["tree"]["children"]] == ["node", "node"]
    assert all(c["unanswered"] == 0 and c["frames"] == 60 for c in stats["tree"]["children"])
    cells = seen["markerless.cells"][-1]
    assert set(cells) == {"room_a_left", "room_a_right", "room_b"}
    assert {name for name, entry in cells.items() if entry["joints"]} == {"room_a_left", "room_a_right"}


SAMPLE = RIGS_DIR.parent.parent / "shared" / "data" / "images" / "mediapipe_samples_pose_test_image.jpg"


@pytest.mark.slow
def test_the_webcam_rig_on_a_video_of_a_person_gives_the_fused_patient(tmp_path):
    from input_plugins.devices.markerless.webcam import probe
    from mocap.markerless.mediapipe_pose import mediapipe_missing
    if mediapipe_missing() is not None or not SAMPLE.is_file():
        pytest.skip(f"needs mediapipe ({mediapipe_missing() or 'installed'}) and {SAMPLE} ({probe()})")
    import cv2
    image = cv2.imread(str(SAMPLE))
    video = tmp_path / "person.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (image.shape[1], image.shape[0]))
    for _ in range(10):
        writer.write(image)
    writer.release()
    doc = yaml.safe_load((RIGS_DIR / "webcam.yaml").read_text())
    root = doc["graph"]["inputs"][0]
    root["tree"][0].update(device=str(video), loop=True, position_m=[3.0, 0.0, 1.0], pitch_deg=0)
    root["treadmill_m"] = [0.5, 0.0, 2.0, 1.0]          # wherever the sample person sits in front of the camera
    path = tmp_path / "webcam.yaml"
    path.write_text(yaml.safe_dump(doc))
    clock = SteppedClock()
    graph = load_rig(path, registry(), Context(clock=clock, bus=SignalBus(clock)))
    graph.open()
    seen: dict = {}
    graph.tap(lambda s: seen.setdefault(s.stream, []).append(s.value))
    root_node = next(n for n in graph.nodes if n.type_name == "markerless_root")
    import time
    progress_s, frames = time.monotonic(), 0
    try:
        while not any(f["person"] is not None for f in seen.get("markerless.fused", [])):
            clock.advance(1 / 30)
            graph.poll()
            assert not root_node.lost, root_node.last_error
            cells = root_node.node.children[0].frames if root_node.node else 0
            if cells > frames:
                frames, progress_s = cells, time.monotonic()
            assert time.monotonic() - progress_s < 120.0, "the webcam cell stalled"
            time.sleep(0.005)
    finally:
        graph.close()
    assert set(seen["markerless.cells"][-1]) == {"webcam"}
    fused = seen["markerless.fused"][-1]["joints"]
    assert {"nose", "eye_l", "ear_r", "shoulder_l", "wrist_r"} <= set(fused)        # MediaPipe's face points too


class HeadScript:
    """The simulated patient at rest on the treadmill, then moving the head on one axis after the other from
    neutral to +40 degrees, through neutral to -40 and back, at 60 degrees a second, resting 1.5 s between (as the
    game's autopilot moves it); ``truth`` keeps (time, angles) of every step."""

    REST_S, SPEED_DPS, AMPLITUDE_DEG, PAUSE_S = 6.0, 60.0, 40.0, 1.5
    AXES = ("flexion", "lateral", "rotation")

    def __init__(self, patient, clock):
        self.patient, self.clock, self.truth = patient, clock, []
        self.cycle_s = 4 * self.AMPLITUDE_DEG / self.SPEED_DPS + self.PAUSE_S

    def angles(self, t_s: float) -> dict[str, float]:
        out = dict.fromkeys(self.AXES, 0.0)
        if t_s > self.REST_S:
            n, u = divmod(t_s - self.REST_S, self.cycle_s)
            if n < len(self.AXES):
                a, d = self.AMPLITUDE_DEG, u * self.SPEED_DPS
                out[self.AXES[int(n)]] = d if d <= a else 2 * a - d if d <= 3 * a else d - 4 * a if d <= 4 * a else 0.0
        return out

    @property
    def end_s(self) -> float:
        return self.REST_S + len(self.AXES) * self.cycle_s + 1.0

    def update(self, dt_s: float) -> None:
        now = self.clock()
        self.patient.speed_kmh = 0.0
        self.patient.head_deg.update(self.angles(now))
        self.truth.append((now, dict(self.patient.head_deg)))
        self.patient.publish(dt_s)


def test_head_movements_on_the_wide_area_rig_are_measured_and_detected_per_axis(tmp_path):
    """Three Wind Gods' measure through the whole chain (the simulated patient's head, three simulated Kinects'
    face points, the fusion, the body): nose and eyes a few centimetres apart, each 1-2 cm off with an error that
    wanders over ~0.4 s, a second sensor's view lost when the face turns 27 degrees past it."""
    import numpy as np
    graph, clock = in_process("wide-area-simulated.yaml", tmp_path)
    patient = next(n for n in graph.nodes if n.type_name == "simulated_patient")
    script = HeadScript(patient.patient, clock)
    patient.autopilot = script
    graph.open()
    seen: dict = {}
    times: dict = {}

    def tap(sample):
        seen.setdefault(sample.stream, []).append(sample.value)
        times.setdefault(sample.stream, []).append(sample.time_s)
    graph.tap(tap)
    try:
        run(graph, clock, script.end_s)
    finally:
        graph.close()
    truth_t = np.array([t for t, _ in script.truth])

    def resting(u: float) -> bool:          # every axis at neutral for the last half second
        return all(max(abs(v) for v in script.angles(u - back).values()) == 0.0 for back in (0.0, 0.25, 0.5))
    for axis in HeadScript.AXES:
        measured = np.array(seen[f"head.{axis}_deg"])
        t = np.array(times[f"head.{axis}_deg"])
        error = measured - np.interp(t, truth_t, [angles[axis] for _, angles in script.truth])
        still = np.array([resting(u) for u in t])
        # Measured (2.2-3.4 rms, max 9 at rest; 4-7 rms moving, lagging ~0.15 s and, with one sensor left seeing
        # the face, that sensor's error: up to 26).
        assert t[0] < HeadScript.REST_S, axis                       # a neutral found while she rested
        assert np.sqrt(np.mean(error[still] ** 2)) < 4.0 and np.abs(error[still]).max() < 10.0, axis
        assert np.sqrt(np.mean(error[~still] ** 2)) < 9.0, axis
    # Every movement seen on its own axis, once each way, and nothing at rest (the neutral band is 5 degrees).
    movements = list(zip(times.get("head.movement", []), seen.get("head.movement", []), strict=True))
    for k, axis in enumerate(HeadScript.AXES):
        start = HeadScript.REST_S + k * script.cycle_s
        mine = [peak for u, (a, peak) in movements if start < u <= start + script.cycle_s + 0.5 and a == axis]
        assert len(mine) == 2 and mine[0] > 15.0 and mine[1] < -15.0, (axis, movements)
    assert len(movements) == 2 * len(HeadScript.AXES), movements
    assert all(seen["markerless.measures"][-1][f"head.{axis}"] is None for axis in HeadScript.AXES)
