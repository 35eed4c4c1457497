"""The rigid_targets node: 6-DOF target poses from mocap.points, as pointer.pose carries a pose; points passed on."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from input_plugins.bus import SignalBus
from input_plugins.catalogue import CATALOGUE
from input_plugins.devices.optical.targets import RigidTargetsNode, pose_signal
from input_plugins.node import Context, NodeError
from input_plugins.plugins.bus_sink import BusSink
from input_plugins.sample import Sample
from mocap.optical.targets import TargetPose, builtin_targets
from mocap.simulate.trial import simulate_trial

RATE_HZ = 60.0


@pytest.fixture(scope="module")
def body():
    return simulate_trial(seed=8, motion="walk", seconds=2.0, markers=40)


def frames(body, names=("head_band", "pointer")):
    """Body points with the targets' markers, and each target's true pose (rotation, translation mm) per frame."""
    rng = np.random.default_rng(2)
    targets = {t.name: t for t in builtin_targets(list(names))}
    out = []
    for f in range(body.points_mm.shape[0]):
        t = f / RATE_HZ
        truth = {"head_band": (Rotation.from_euler("ZXY", [30 * np.sin(t), 10 * np.sin(2 * t), 5.0], degrees=True),
                               np.array([20.0, -30.0, 1650.0 + 5 * t])),
                 "pointer": (Rotation.from_euler("ZXY", [60 * t - 20, -15.0, 25 * np.cos(t)], degrees=True),
                             np.array([300.0 + 200 * t, 450.0, 1100.0])),
                 "treadmill_frame": (Rotation.identity(), np.zeros(3))}
        body_points = body.points_mm[f][np.isfinite(body.points_mm[f]).all(axis=1)]
        cloud = np.vstack([body_points] + [targets[n].markers_mm @ truth[n][0].as_matrix().T + truth[n][1]
                                           for n in names])
        out.append((t, cloud[rng.permutation(len(cloud))], body_points, {n: truth[n] for n in names}))
    return out


def opened(config=None, **options):
    node = RigidTargetsNode({**(config or {}), **options})
    node.open()
    received: list[Sample] = []
    node.connect(received.append)
    return node, received


def test_the_target_signals_are_catalogued_as_pointer_pose():
    for name in ("head_band", "pointer", "treadmill_frame"):
        assert CATALOGUE[f"target.{name}.pose"].unit == CATALOGUE["pointer.pose"].unit == "m, deg"


def test_poses_in_metres_and_degrees_as_pointer_pose(body):
    node, received = opened(targets=["head_band", "pointer"])
    for t, cloud, _, truth in frames(body):
        received.clear()
        node.on_sample(Sample(t, "mocap.points", cloud, "mm"))
        poses = {s.stream: s for s in received if s.stream.startswith("target.")}
        assert set(poses) == {"target.head_band.pose", "target.pointer.pose"}
        for name, (rotation, translation_mm) in truth.items():
            sample = poses[f"target.{name}.pose"]
            assert sample.unit == "m, deg" and sample.time_s == t and len(sample.value) == 6
            x, y, z, h, p, r = sample.value
            assert np.allclose([x, y, z], translation_mm / 1000.0, atol=1e-6)
            # heading about z, pitch about x, roll about y: the Hydra's pointer.pose convention
            assert np.allclose([h, p, r], rotation.as_euler("ZXY", degrees=True), atol=1e-4)
        assert received[-1].stream == "mocap.points" and received[-1].value is cloud      # passed on as it came
    stats = node.stats()
    assert stats["targets"]["head_band"]["searched"] == 1 and stats["dropped"] == 0


def test_the_conventions_by_hand():
    def pose(rotation):
        return TargetPose("t", rotation.as_matrix(), np.array([1000.0, -250.0, 1500.0]), 0.0, np.zeros(3, int))
    assert pose_signal(pose(Rotation.identity())) == (1.0, -0.25, 1.5, 0.0, 0.0, 0.0)
    assert pose_signal(pose(Rotation.from_euler("z", 30, degrees=True)))[3:] == (30.0, 0.0, 0.0)
    assert pose_signal(pose(Rotation.from_euler("x", 20, degrees=True)))[3:] == (0.0, 20.0, 0.0)
    assert pose_signal(pose(Rotation.from_euler("y", -10, degrees=True)))[3:] == (0.0, 0.0, -10.0)


def test_the_targets_points_can_be_kept_from_the_skeleton(body):
    node, received = opened(targets=["head_band", "pointer"], remove_target_points=True)
    for t, cloud, body_points, _ in frames(body)[:20]:
        received.clear()
        node.on_sample(Sample(t, "mocap.points", cloud, "mm"))
        points = received[-1]
        assert points.stream == "mocap.points" and points.unit == "mm"
        assert len(points.value) == len(body_points)
        assert {tuple(p) for p in points.value.round(6)} == {tuple(p) for p in body_points.round(6)}


def test_the_pointer_target_may_drive_pointer_pose(body):
    node, received = opened(pointer_target="pointer")
    t, cloud, _, _ = frames(body)[0]
    node.on_sample(Sample(t, "mocap.points", cloud, "mm"))
    by_name = {s.stream: s.value for s in received}
    assert by_name["pointer.pose"] == by_name["target.pointer.pose"]
    assert "target.treadmill_frame.pose" not in by_name            # not in view: not published
    node, received = opened(targets=["head_band"])
    node.on_sample(Sample(t, "mocap.points", cloud, "mm"))
    assert [s.stream for s in received] == ["target.head_band.pose", "mocap.points"]


def test_other_samples_pass_through_and_bad_frames_are_counted():
    node, received = opened()
    skeleton = Sample(0.0, "mocap.skeleton", {"template": "full_body"})
    node.on_sample(skeleton)
    node.on_sample(Sample(0.0, "speech.command", "go"))
    node.on_sample(Sample(0.1, "mocap.points", "not points"))
    node.on_sample(Sample(0.1, "mocap.points", np.zeros((4, 2))))
    assert received[0] is skeleton and [s.stream for s in received] == ["mocap.skeleton", "speech.command"]
    assert node.dropped == 2
    node.on_sample(Sample(0.2, "mocap.points", np.zeros((0, 3))))      # an empty frame is a frame
    assert received[-1].stream == "mocap.points" and node.dropped == 2


def test_bad_configuration_names_what_to_fix(tmp_path):
    with pytest.raises(NodeError, match="rigid_targets: .*no built-in target 'wand'; fix: choose from head_band"):
        opened(targets=["wand"])
    bad = tmp_path / "stick.yaml"
    bad.write_text("name: stick\nmarkers_mm: [[0, 0, 0], [100, 0, 0]]\n")
    with pytest.raises(NodeError, match=f"rigid_targets: {bad}: markers_mm: 2 markers; fix: "):
        opened(targets=[str(bad)])
    with pytest.raises(NodeError, match="pointer_target 'wand' is none of the targets"):
        opened(pointer_target="wand")
    with pytest.raises(NodeError, match="unknown parameters"):
        RigidTargetsNode({"target": ["pointer"]})


def test_on_the_bus(body):
    bus = SignalBus()
    context = Context(bus=bus)
    node = RigidTargetsNode({"targets": ["pointer"]}, context)
    node.open()
    sink = BusSink({}, context)
    sink.add_input(node)
    sink.open()
    for t, cloud, _, _ in frames(body, names=("pointer",))[:5]:
        node.on_sample(Sample(t, "mocap.points", cloud, "mm"))
    signal = bus.get("target.pointer.pose")
    assert signal is not None and signal.unit == "m, deg" and len(signal.value) == 6
    assert bus.value("mocap.points") is not None
