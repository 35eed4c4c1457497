"""Rig files build graphs; bad rigs name the file and line; failing nodes are retried, the rest runs."""
import textwrap

import pytest

from input_plugins.bus import SignalBus
from input_plugins.clock import SteppedClock
from input_plugins.graph import Graph
from input_plugins.node import Context, NodeError, Sink, Source
from input_plugins.plugins.keyboard import KeyState
from input_plugins.registry import Registry
from input_plugins.rig import DEFAULT_RIG, RigError, load_rig
from input_plugins.sample import Sample
from tests.conftest import fake_distribution


@pytest.fixture(scope="module")
def registry():
    return Registry.discover()


def write(tmp_path, text):
    path = tmp_path / "rig.yaml"
    path.write_text(textwrap.dedent(text))
    return path


def test_every_built_in_plugin_is_registered_and_valid(registry):
    expected = {"bus", "keyboard", "mouse", "simulated_patient", "recorder", "replay", "tcp_server", "tcp_client"}
    assert expected <= set(registry.types)
    assert all(info.origin == "built-in" for name, info in registry.plugins.items() if name in expected)


def test_the_default_rig_drives_the_bus_from_the_keyboard(registry):
    clock = SteppedClock()
    bus, keys = SignalBus(clock), KeyState()
    graph = load_rig(DEFAULT_RIG, registry, Context(clock=clock, bus=bus, keyboard=keys))
    graph.open()
    for _ in range(120):   # two seconds of holding the key
        clock.advance(1 / 60)
        keys.update({"reach_right"}, set())
        graph.poll()
    assert bus.value("reach.right.height_m") > 1.9
    assert bus.value("reach.left.height_m") < 1.0
    keys.update(set(), {"say_go"})
    clock.advance(1 / 60)
    graph.poll()
    assert bus.value("speech.command") == "go"


def test_unknown_type_names_file_line_and_known_types(tmp_path, registry):
    path = write(tmp_path, """\
        schema: 1
        graph:
          type: bus
          inputs:
            - type: keyboard
            - type: warp_drive
        """)
    with pytest.raises(RigError) as error:
        load_rig(path, registry, Context())
    message = str(error.value)
    assert f"{path}:6" in message and "warp_drive" in message
    assert "simulated_patient" in message and "keyboard" in message


@pytest.mark.parametrize("body,problem", [
    ("graph:\n  type: keyboard\n", "top of a tree must be a sink"),
    ("graph:\n  type: bus\n  inputs:\n    - type: bus\n", "sinks go at the top"),
    ("graph:\n  type: bus\n  inputs:\n    - type: keyboard\n      inputs:\n        - type: mouse\n",
     "takes no inputs"),
    ("graph:\n  type: bus\n  inputs:\n    - type: simulated_patient\n      rate_hz: fast\n", "must be float"),
    ("graph:\n  type: bus\n  inputs:\n    - type: simulated_patient\n      colour: red\n", "unknown parameters"),
    ("graph:\n  type: bus\n  inputs:\n    - type: replay\n", "'path' is required"),
    ("graph:\n  type: bus\n  inputs: [unclosed\n", "not valid YAML"),
    ("nodes: []\n", "graph:"),
    ("schema: 7\ngraph:\n  type: bus\n", "schema 7"),
    ("graph:\n  inputs: []\n", "needs a `type:`"),
    ("graph:\n  type: [1, 2]\n", "must be a node type name"),
    ("graph:\n  type: bus\n  inputs: {a: 1}\n", "must be a list"),
    ("graph:\n  type: bus\n  inputs: [3]\n", "needs a `type:`"),
])
def test_bad_rigs_are_refused_clearly(tmp_path, registry, body, problem):
    with pytest.raises(RigError, match=problem) as error:
        load_rig(write(tmp_path, body), registry, Context())
    assert str(tmp_path / "rig.yaml") in str(error.value)


def test_a_missing_rig_file(tmp_path, registry):
    with pytest.raises(RigError, match="cannot be read"):
        load_rig(tmp_path / "nope.yaml", registry, Context())


class Flaky(Source):
    """Fails to open twice, then works; fails to poll when told to."""
    type_name = "flaky"

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.opens, self.fail_poll = 0, False

    def open(self):
        self.opens += 1
        if self.opens <= 2:
            raise OSError("device not found")

    def poll(self, now_s):
        if self.fail_poll:
            raise OSError("device unplugged")
        self.emit(Sample(now_s, "flaky.value", 1.0))


class Steady(Source):
    type_name = "steady"

    def poll(self, now_s):
        self.emit(Sample(now_s, "steady.value", 2.0))


class Collect(Sink):
    type_name = "collect"

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.got = []

    def on_sample(self, sample):
        self.got.append(sample.stream)


def test_a_lost_device_is_retried_with_backoff_and_the_rest_keeps_running():
    clock = SteppedClock()
    context = Context(clock=clock)
    sink, flaky, steady = Collect({}, context), Flaky({}, context), Steady({}, context)
    sink.add_input(flaky)
    sink.add_input(steady)
    graph = Graph([sink])
    graph.open()
    assert flaky.lost and "device not found" in flaky.last_error
    retry_times = []
    for _ in range(40):
        clock.advance(0.1)
        before = flaky.opens
        graph.poll()
        if flaky.opens != before:
            retry_times.append(round(clock(), 1))
    assert retry_times[:2] == [0.5, 1.5]          # 0.5 s, then 1 s later: the backoff doubles
    assert not flaky.lost
    assert "steady.value" in sink.got and "flaky.value" in sink.got
    flaky.fail_poll = True
    clock.advance(0.1)
    graph.poll()
    assert flaky.lost and "unplugged" in flaky.last_error
    count = sink.got.count("steady.value")
    clock.advance(0.1)
    graph.poll()
    assert sink.got.count("steady.value") == count + 1


def test_node_config_validation():
    with pytest.raises(NodeError, match="required"):
        Registry.discover().types["recorder"]({}, Context())


def test_graph_runs_in_a_thread():
    import time
    context = Context()
    sink, steady = Collect({}, context), Steady({}, context)
    sink.add_input(steady)
    graph = Graph([sink])
    graph.open()
    graph.start(rate_hz=200)
    time.sleep(0.2)
    graph.close()
    assert 10 < len(sink.got) < 100


def test_a_broken_entry_point_is_listed_not_activated(tmp_path, monkeypatch):
    fake_distribution(tmp_path, "bad-plugin", "[magupta.input_plugins]\nbad = bad_plugin:NotANode\n"
                      "ghost = no_such_module:Thing\n", "bad_plugin", "class NotANode: type_name = 'bad'\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    registry = Registry.discover()
    assert "bad" not in registry.types and "ghost" not in registry.types
    assert "not a subclass" in registry.plugins["bad"].problem
    assert "ModuleNotFoundError" in registry.plugins["ghost"].problem
    assert registry.plugins["bad"].origin == "entry point from bad-plugin"
    assert "bus" in registry.types


@pytest.mark.parametrize("rig", sorted(DEFAULT_RIG.parent.glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_rig_loads(rig, registry):
    graph = load_rig(rig, registry, Context(bus=SignalBus(), keyboard=KeyState()))
    assert graph.sinks and graph.nodes


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=150, deadline=None)
@given(st.text(max_size=300))
def test_random_text_as_a_rig_is_refused_cleanly(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "rig.yaml"
    path.write_text(text)
    try:
        load_rig(path, Registry.discover(), Context(bus=SignalBus(), keyboard=KeyState()))
    except RigError as error:
        assert str(path) in str(error)


def test_a_node_can_be_shared_by_id_and_ref(tmp_path, registry):
    path = write(tmp_path, """\
        graph:
          - type: bus
            inputs:
              - type: simulated_patient
                id: body
          - type: recorder
            path: %s
            inputs:
              - ref: body
        """ % (tmp_path / "r.mgrec"))
    graph = load_rig(path, registry, Context(bus=SignalBus()))
    assert [n.type_name for n in graph.nodes].count("simulated_patient") == 1


@pytest.mark.parametrize("body,problem", [
    ("graph:\n  type: bus\n  inputs:\n    - ref: nobody\n", "names no node"),
    ("graph:\n  type: bus\n  inputs:\n    - {type: keyboard, id: k}\n    - {type: mouse, id: k}\n", "used twice"),
])
def test_bad_references(tmp_path, registry, body, problem):
    with pytest.raises(RigError, match=problem):
        load_rig(write(tmp_path, body), registry, Context())
