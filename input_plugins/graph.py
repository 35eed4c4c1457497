"""The running input graph: polls every node, retries lost devices with backoff, optionally in a thread.

>>> from input_plugins.node import Source, Sink
>>> from input_plugins.sample import Sample
>>> class Ticker(Source):
...     type_name = "ticker"
...     def poll(self, now_s): self.emit(Sample(now_s, "tick", 1))
>>> class Collect(Sink):
...     type_name = "collect"
...     got = []
...     def on_sample(self, s): self.got.append(s.value)
>>> sink, ticker = Collect(), Ticker()
>>> sink.add_input(ticker)
>>> graph = Graph([sink]); graph.open(); graph.poll(); sink.got
[1]
"""
from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable

from input_plugins.node import BACKOFF_MAX_S, Node
from input_plugins.sample import Sample

log = logging.getLogger(__name__)


def _walk(roots: Iterable[Node]) -> list[Node]:
    """Every node once, inputs before the nodes that read them (sources first)."""
    order, seen = [], set()

    def visit(node: Node) -> None:
        if id(node) in seen:
            return
        seen.add(id(node))
        for child in node.inputs:
            visit(child)
        order.append(node)

    for root in roots:
        visit(root)
    return order


class Graph:
    def __init__(self, sinks: list[Node], name: str = "rig") -> None:
        self.sinks = sinks
        self.name = name
        self.nodes = _walk(sinks)
        self.clock = sinks[0].context.clock if sinks else time.monotonic
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.polls = 0

    @property
    def sources(self) -> list[Node]:
        return [n for n in self.nodes if n.kind == "source" or not n.inputs and n.kind != "sink"]

    def tap(self, listener: Callable[[Sample], None], what: str = "sinks") -> None:
        """Receive every sample that reaches a sink (what the game sees), or with ``what="sources"``
        every sample the raw sources emit (to re-run filters later)."""
        if what == "sources":
            feeders = [n for n in self.nodes if n.kind == "source"]
        else:
            feeders = list({id(child): child for sink in self.sinks for child in sink.inputs}.values())
        for node in feeders:
            node.connect(listener)

    # --- life cycle ------------------------------------------------------------------------------
    def open(self) -> None:
        for node in self.nodes:
            self._try_open(node, self.clock())

    def _try_open(self, node: Node, now_s: float) -> None:
        try:
            node.open()
            if node.lost:
                log.warning("%s: back (%s)", node.type_name, self.name)
            node.lost, node.last_error, node.backoff_s = False, "", 0.5
        except Exception as exc:   # a missing device must not stop the rest of the rig
            self._mark_lost(node, exc, now_s)

    def _mark_lost(self, node: Node, exc: Exception, now_s: float) -> None:
        if not node.lost:
            log.warning("%s: lost (%s): %s", node.type_name, self.name, exc)
        node.lost, node.last_error = True, f"{exc.__class__.__name__}: {exc}"
        node.retry_at_s = now_s + node.backoff_s
        node.backoff_s = min(BACKOFF_MAX_S, node.backoff_s * 2)
        try:
            node.close()
        except Exception:
            pass

    def poll(self) -> None:
        """One pass: reopen what is due, then let every healthy node produce what is ready."""
        now_s = self.clock()
        self.polls += 1
        for node in self.nodes:
            if node.lost:
                if now_s >= node.retry_at_s:
                    self._try_open(node, now_s)
                if node.lost:
                    continue
            try:
                node.poll(now_s)
            except Exception as exc:
                self._mark_lost(node, exc, now_s)

    def close(self) -> None:
        self.stop()
        for node in reversed(self.nodes):
            try:
                node.close()
            except Exception as exc:
                log.warning("%s: close failed: %s", node.type_name, exc)

    # --- threading -------------------------------------------------------------------------------
    def start(self, rate_hz: float = 250.0) -> None:
        """Poll in a background thread at ``rate_hz`` (the in-process mode of a real rig)."""
        period = 1.0 / rate_hz
        self._stop.clear()

        def loop() -> None:
            next_s = time.monotonic()
            while not self._stop.is_set():
                self.poll()
                next_s += period
                delay = next_s - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)
                else:
                    next_s = time.monotonic()   # running late: do not try to catch up in a burst

        self._thread = threading.Thread(target=loop, name=f"input-graph-{self.name}", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        if self._thread is not None:
            self._stop.set()
            self._thread.join(timeout=2.0)
            self._thread = None

    def stats(self) -> list[dict]:
        return [node.stats() for node in self.nodes]
