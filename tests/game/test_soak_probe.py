"""The soak's look inside the game: every container below the roots is found by its shortest path, queues by
their qsize, without walking into Panda3D objects or back into the app."""
import collections
import json
import queue

import numpy as np

from game.soak_probe import MAX_ITEMS, container_sizes, rss_mb


class Thing:
    def __init__(self, **attributes) -> None:
        self.__dict__.update(attributes)


def test_containers_of_nodes_are_found_with_queue_sizes_and_array_sizes():
    audio = queue.Queue()
    for _ in range(3):
        audio.put(b"chunk")
    speech = Thing(type_name="speech", _queue=audio, _heard=[("stop", 0.3)], history=collections.deque([1, 2]))
    tracker = Thing(type_name="mocap_tracker", session=Thing(milliseconds=[1.0] * 7, pose=np.zeros((4, 3))))
    graph = Thing(nodes=[speech, tracker], name="rig")
    sizes = container_sizes({"graph": graph})
    assert sizes == {"graph.nodes": 2, "graph.nodes.0:speech._queue": 3, "graph.nodes.0:speech._heard": 1,
                     "graph.nodes.0:speech.history": 2, "graph.nodes.1:mocap_tracker.session.milliseconds": 7,
                     "graph.nodes.1:mocap_tracker.session.pose": 12}


def test_a_shared_object_is_named_by_its_shortest_path_and_counted_once():
    backlog = Thing(frames=[1, 2, 3])
    deep = Thing(a=Thing(b=Thing(c=backlog)))
    sizes = container_sizes({"deep": deep, "bus": Thing(backlog=backlog)})
    assert sizes == {"bus.backlog.frames": 3}


def test_the_app_big_containers_and_panda3d_objects_are_not_walked_into():
    from panda3d.core import NodePath
    app = Thing(scenes=[1])
    many = [Thing(hidden=[1]) for _ in range(MAX_ITEMS + 1)]
    sizes = container_sizes({"session": Thing(app=app, samples=many, label=NodePath("notice"))}, skip=(app,))
    assert sizes == {"session.samples": MAX_ITEMS + 1}


def test_resident_memory_is_a_plausible_number_of_megabytes():
    assert 10 < rss_mb() < 100_000
    json.dumps({"rss_mb": rss_mb()})
