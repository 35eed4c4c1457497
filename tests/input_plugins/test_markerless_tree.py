"""The markerless tree: cells and nodes in processes over loopback ZeroMQ, merging, dropping, restarting."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from input_plugins.devices.markerless import wire
from input_plugins.devices.markerless.process import InProcessChild
from input_plugins.devices.markerless.tree import TreeNode, parse_tree
from tests.input_plugins.markerless_helpers import kinect_file, register_scripted, wait_gone

STALL_S = 60.0            # no progress for this long is a stall (never a pass criterion)


def run_frames(node: TreeNode, frames: int, start: int = 0, lockstep: bool = True) -> list:
    out = []
    for f in range(start, start + frames):
        node.trigger(f, f / 30.0, [], lockstep=lockstep)
        out += node.pump(STALL_S if lockstep else 0.0)
    return out


def test_wire_round_trip_and_junk_is_refused():
    message = wire.decode(wire.encode_pose("k1", 4, 1.5, 1.25, {"cell": "k1", "time_s": 0.1, "frame": 4,
                                                                "people": []}))
    assert (message["kind"], message["trigger"], message["pose"]["frame"]) == ("pose", 4, 4)
    for junk in (b"", b"\x93\x01\x02\x03", json.dumps({"v": 1}).encode()):
        with pytest.raises(wire.WireError):
            wire.decode(junk)
    import msgpack
    with pytest.raises(wire.WireError, match="'trigger'"):
        wire.decode(msgpack.packb({"v": 1, "kind": "pose", "name": "k", "trigger": "x", "sent_s": 0.0,
                                   "origin_s": 0.0, "pose": {}}))
    with pytest.raises(wire.WireError, match="version"):
        wire.decode(msgpack.packb({"v": 2, "kind": "stop"}))


def test_a_bad_tree_names_the_entry_and_the_field():
    with pytest.raises(ValueError, match=r"tree\[1\]: each entry is either a cell"):
        parse_tree([{"cell": "a", "type": "webcam"}, {"name": "b"}])
    with pytest.raises(ValueError, match=r"tree\[0\] \(node n\)\.children\[0\] \(cell k\): type 'kinect'"):
        parse_tree([{"node": "n", "children": [{"cell": "k", "type": "kinect"}]}])
    with pytest.raises(ValueError, match="used twice"):
        parse_tree([{"cell": "a", "type": "webcam"}, {"cell": "a", "type": "webcam"}])
    with pytest.raises(ValueError, match="fuser 'best_ever'"):
        parse_tree([{"node": "n", "fuser": "best_ever", "children": [{"cell": "a", "type": "webcam"}]}])
    with pytest.raises(ValueError, match="a list of cells"):
        parse_tree([{"node": "n", "children": []}])


def test_a_cell_that_cannot_open_says_why_through_the_wire():
    child = InProcessChild({"role": "cell", "cell": "k1", "type": "kinect_recording", "path": "/no/such/file.txt"})
    (message,) = [wire.decode(m) for m in child.receive()]
    assert message["kind"] == "error" and "/no/such/file.txt: no such file" in message["message"]
    node = TreeNode("root", parse_tree([{"cell": "k1", "type": "kinect_recording", "path": "/no/such/file.txt"}],
                                       processes=False), fuser="thesis")
    with pytest.raises(ConnectionError, match="cell k1: cell k1: /no/such/file.txt: no such file"):
        node.open()


def test_in_process_a_node_merges_its_cells_and_forwards_their_messages_as_sources(tmp_path):
    path = str(kinect_file(tmp_path / "k.txt"))
    specs = parse_tree([{"cell": "k1", "type": "kinect_recording", "path": path, "position_m": [3.0, 0.0, 1.0]},
                        {"node": "room", "children": [{"cell": "k2", "type": "kinect_recording", "path": path,
                                                       "position_m": [3.0, 0.05, 1.0]}]}], processes=False)
    node = TreeNode("root", specs, fuser="thesis")
    node.open()
    try:
        out = run_frames(node, 20)
    finally:
        node.close()
    assert [m.frame for m in out] == list(range(20))
    last = out[-1].message
    assert len(last.people) == 1                                  # the same person in both cells: one fused
    assert [s.cell for s in last.sources] == ["k1", "room"]
    assert [s.cell for s in last.sources[1].sources] == ["k2"]   # a node's message carries its cells' messages
    assert node.stats()["incomplete"] == 0


def test_a_cell_quiet_for_two_frames_is_dropped_and_an_empty_pose_clears_it_at_once(monkeypatch):
    register_scripted(monkeypatch)
    specs = parse_tree([{"cell": "steady", "type": "scripted", "x_m": 0.0},
                        {"cell": "flaky", "type": "scripted", "x_m": 0.02, "quiet": [5, 6, 7], "empty": [12]}],
                       processes=False)
    node = TreeNode("root", specs, fuser="thesis", wait_s=0.0)     # in real time: nobody waits for a late cell
    node.open()
    try:
        merged = run_frames(node, 15, lockstep=False)
        counted = {m.frame: [s.cell for s in m.message.sources] for m in merged}
        people = {m.frame: len(m.message.people) for m in merged}
    finally:
        node.close()
    assert counted[4] == ["steady", "flaky"]
    assert counted[5] == ["steady", "flaky"]          # one frame missed: its last pose still counts
    assert counted[6] == ["steady"]                   # no update for two frames: invalid
    assert counted[7] == ["steady"]
    assert counted[8] == ["steady", "flaky"]          # back
    assert counted[12] == ["steady", "flaky"]         # it answered "nobody": still a source (the panel) ...
    assert people[12] == 1 and not merged[12].message.sources[1].people    # ... but nothing of it is merged
    assert node.stats()["children"][1]["unanswered"] == 3


def test_cells_and_a_node_in_processes_answer_every_trigger_and_close_leaves_no_process(tmp_path):
    path = str(kinect_file(tmp_path / "k.txt"))
    specs = parse_tree([{"cell": "k1", "type": "kinect_recording", "path": path},
                        {"node": "room", "children": [{"cell": "k2", "type": "kinect_recording", "path": path}]}],
                       processes=True)
    node = TreeNode("root", specs, fuser="filtered")
    node.open()
    pids = [child.handle.pid for child in node.children]
    try:
        assert len(set(pids)) == 2 and os.getpid() not in pids
        out = run_frames(node, 30)
        assert [m.frame for m in out] == list(range(30))
        assert all(len(m.message.sources) == 2 for m in out)
        assert all(c["unanswered"] == 0 and c["frames"] == 30 for c in node.stats()["children"])
    finally:
        node.close()
    assert wait_gone(pids), "a child process outlived close()"


def test_a_killed_cell_process_is_restarted_with_backoff_and_reconnects(tmp_path):
    path = str(kinect_file(tmp_path / "k.txt"))
    node = TreeNode("root", parse_tree([{"cell": "k1", "type": "kinect_recording", "path": path},
                                        {"cell": "k2", "type": "kinect_recording", "path": path}], processes=True),
                    fuser="thesis", silent_s=5.0)
    node.open()
    try:
        run_frames(node, 5)
        victim = node.children[1]
        old_pid = victim.handle.pid
        os.kill(old_pid, signal.SIGKILL)
        frame, progress_s, backoffs = 5, time.monotonic(), set()
        # Frames go on without it (it is not waited for once dead) until it has restarted and answers again.
        while not (victim.restarts >= 1 and victim.ready and victim.answered >= frame - 1 and victim.answered > 5):
            merged = run_frames(node, 1, frame)
            backoffs.add(victim.backoff_s)
            frame += 1
            if merged:
                progress_s = time.monotonic()
            assert time.monotonic() - progress_s < STALL_S, "the tree stalled after a cell was killed"
            time.sleep(0.01)
        assert victim.handle.pid != old_pid
        sources = [s.cell for s in run_frames(node, 3, frame)[-1].message.sources]
        assert sources == ["k1", "k2"]
        assert not victim.dead and victim.restarts == 1
        assert 1.0 in backoffs                       # restarted after 0.5 s; a second failure would wait 1 s
    finally:
        node.close()


ORPHAN = """
import json, os, sys
sys.path.insert(0, {root!r})
from input_plugins.devices.markerless.tree import TreeNode, parse_tree
node = TreeNode("root", parse_tree([{{"node": "room", "children": [{{"cell": "k", "type": "kinect_recording",
                                                                   "path": {path!r}}}]}}]), fuser="thesis")
node.open()
print(node.children[0].handle.pid, flush=True)
os._exit(0)          # dies without closing anything, as a killed game would
"""


def test_a_node_whose_parent_died_exits_and_takes_its_cells_with_it(tmp_path):
    path = str(kinect_file(tmp_path / "k.txt"))
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    result = subprocess.run([sys.executable, "-c", ORPHAN.format(root=root, path=path)], capture_output=True,
                            text=True, timeout=120)
    node_pid = int(result.stdout.split()[0])
    cell_pids = [int(p) for p in subprocess.run(["pgrep", "-P", str(node_pid)], capture_output=True,
                                                text=True).stdout.split()]
    assert wait_gone([node_pid, *cell_pids]), "an orphaned node (or its cell) kept running"


def test_a_killed_node_takes_its_cells_with_it_and_comes_back_with_new_ones(tmp_path):
    import subprocess as sp
    path = str(kinect_file(tmp_path / "k.txt"))
    node = TreeNode("root", parse_tree([{"node": "room", "children": [
        {"cell": "k1", "type": "kinect_recording", "path": path},
        {"cell": "k2", "type": "kinect_recording", "path": path, "process": False}]}], processes=True),
        fuser="thesis", silent_s=5.0)
    node.open()
    try:
        run_frames(node, 3)
        room = node.children[0]
        old_node = room.handle.pid
        old_cells = [int(p) for p in sp.run(["pgrep", "-P", str(old_node)], capture_output=True,
                                            text=True).stdout.split()]
        assert len(old_cells) == 1                       # k1 its own process, k2 inside the node's
        os.kill(old_node, signal.SIGKILL)
        frame, progress_s = 3, time.monotonic()
        while not (room.restarts >= 1 and room.ready and room.answered > 3):
            if run_frames(node, 1, frame):
                progress_s = time.monotonic()
            frame += 1
            assert time.monotonic() - progress_s < STALL_S, "the tree stalled after its node was killed"
            time.sleep(0.01)
        assert wait_gone(old_cells), "the killed node's cell outlived it"
        last = run_frames(node, 2, frame)[-1].message
        assert [s.cell for s in last.sources] == ["room"] and [s.cell for s in last.sources[0].sources] == ["k1", "k2"]
    finally:
        node.close()


def test_a_remote_node_started_by_hand_connects_to_its_explicit_endpoints(tmp_path):
    # As a node on another room's PC: the root only listens on the configured port; the node is started there.
    path = str(kinect_file(tmp_path / "k.txt"))
    import socket
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    if port >= 65534:
        port = 50000
    node = TreeNode("root", parse_tree([{"node": "room_b", "remote": True, "port": port},
                                        {"cell": "local", "type": "kinect_recording", "path": path}],
                                       processes=False), fuser="thesis", silent_s=5.0)
    node.open()                                       # not waited for: it may start later
    remote = subprocess.Popen([sys.executable, "-m", "input_plugins.devices.markerless.process", json.dumps(
        {"role": "node", "node": "room_b", "fuser": "thesis", "trigger": f"tcp://127.0.0.1:{port}",
         "data": f"tcp://127.0.0.1:{port + 1}", "parent_pid": 0,
         "children": [{"role": "cell", "cell": "k_b", "type": "kinect_recording", "path": path, "process": False}]})])
    try:
        frame, progress_s = 0, time.monotonic()
        child = node.children[0]
        while not (child.ready and child.answered >= 0 and child.answered == frame - 1):
            run_frames(node, 1, frame, lockstep=False)
            frame += 1
            node.pump(0.05)
            assert time.monotonic() - progress_s < STALL_S, "the remote node never answered"
        sources = run_frames(node, 3, frame)[-1].message.sources
        assert [s.cell for s in sources] == ["room_b", "local"] and sources[0].sources[0].cell == "k_b"
    finally:
        node.close()
        remote.send_signal(signal.SIGTERM)
        remote.wait(timeout=30)
    with pytest.raises(ValueError, match="a remote node needs `port:`"):
        parse_tree([{"node": "room_b", "remote": True}])
    with pytest.raises(ValueError, match="'children' goes in the spec it is started with there"):
        parse_tree([{"node": "room_b", "remote": True, "port": 5800, "children": []}])
