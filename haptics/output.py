"""The output side: the rig's haptic devices driven by one output thread on the monotonic clock.

`HapticOutput` takes `TactorCommand`s from any thread (`submit` never blocks: a bounded inbox that drops and
counts when full), schedules their pulses (`haptics.scheduler`), clamps them to each device's safety limits and
duty cycle (`haptics.safety`) and sends every device the intensities of all its tactors whenever they change. The
thread sleeps exactly until the next change (a pulse's start or end, a keep-alive, a check), so pulse trains keep
their timing whatever the game's frame rate.

Safety: `all_off` turns every motor off at once from any thread (sensor lost, the therapist's key, pause, exit);
`close` ends with every motor off; an exit (atexit) or an uncaught exception in any thread (sys.excepthook,
threading.excepthook) turns every running output off. The frame loop calls `heartbeat` each frame: when it stops
for `stall_s` the output thread turns everything off by itself (the loop is stuck) and resumes with the next
`submit`. ``python -m haptics stop`` from another terminal raises a flag the thread polls (`haptics.safety`).
A killed process is covered by the devices themselves: the board's watchdog stops its motors 100 ms after the
host falls silent, bHaptics frames and vest puffs end on their own.

For real hardware `haptics.rig_output.output_from_config` puts all of this in a child process (`haptics.process`,
same calls), where the game's GIL cannot delay it.

A device that fails is reported lost (a log line, `stats`) and reopened with the input layer's backoff while the
others go on. In tests, `step` runs one turn of the thread on a stepped clock:

>>> from haptics.commands import TactorCommand
>>> clock = [100.0]
>>> out = HapticOutput.from_config([{"type": "simulated_haptics", "name": "sleeve", "tactors": 4,
...                                  "max_intensity": 0.8}], "rig.yaml", clock=lambda: clock[0])
>>> sent = []
>>> out.on_command = lambda t, dev, tactor, level, ms, mode: sent.append((t, dev, tactor, level, ms, mode))
>>> out.start(thread=False)
>>> out.submit([TactorCommand("sleeve", 1, 1.0, 50.0, "cue")])
>>> _ = out.step(); out.state(), sent
({'sleeve': [0.0, 0.8, 0.0, 0.0]}, [(100.0, 'sleeve', 1, 0.8, 50.0, 'cue')])
>>> clock[0] = 100.05; _ = out.step(); out.state()
{'sleeve': [0.0, 0.0, 0.0, 0.0]}
>>> out.close()
"""
from __future__ import annotations

import atexit
import logging
import os
import sys
import threading
import time
import weakref
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from types import TracebackType
from typing import Any

from haptics.commands import TactorCommand
from haptics.devices.base import HapticDevice, OutputConfigError, build_device
from haptics.safety import STOP_POLL_S, DutyGuard, register_output, stop_requested
from haptics.scheduler import Pulse, PulseScheduler
from input_plugins.node import BACKOFF_MAX_S, BACKOFF_START_S

__all__ = ["HapticDevice", "HapticOutput", "OutputConfigError", "CommandListener"]

log = logging.getLogger(__name__)

STALL_S = 0.25             # heartbeat silence that counts as a stuck frame loop
QUEUE_SIZE = 4096          # commands waiting for the output thread; beyond this they are dropped and counted
MAX_SLEEP_S = 0.05         # the thread looks round at least this often
LATE_WINDOW = 4096         # onset delays kept for stats

CommandListener = Callable[[float, str, int, float, float, str], None]

_LIVE: weakref.WeakSet[HapticOutput] = weakref.WeakSet()


def register_live(output: HapticOutput) -> None:
    """``output`` is running: exit and crashes turn it off (installs the hooks once per process)."""
    _install_hooks()
    _LIVE.add(output)
_HOOKS_INSTALLED = False


def _all_off_everywhere(reason: str) -> None:
    for output in list(_LIVE):
        try:
            output.all_off(reason)
        except Exception:          # a crash path must not raise
            log.exception("haptics: all_off on %s failed", reason)


def _install_hooks() -> None:
    """Once per process: an uncaught exception anywhere turns every running output off; so does exit."""
    global _HOOKS_INSTALLED
    if _HOOKS_INSTALLED:
        return
    _HOOKS_INSTALLED = True
    previous_hook = sys.excepthook
    previous_thread_hook = threading.excepthook

    def excepthook(kind: type[BaseException], value: BaseException, tb: TracebackType | None) -> None:
        _all_off_everywhere(f"crash: {kind.__name__}")
        previous_hook(kind, value, tb)

    def thread_excepthook(args: threading.ExceptHookArgs) -> None:
        _all_off_everywhere(f"crash in thread {args.thread.name if args.thread else '?'}: {args.exc_type.__name__}")
        previous_thread_hook(args)

    sys.excepthook = excepthook
    threading.excepthook = thread_excepthook
    atexit.register(_close_everywhere)


def _raise_priority() -> str:
    """Real-time (SCHED_FIFO) priority for the calling thread where the OS grants it, else a better nice; what was
    granted ("" when nothing). The output thread sleeps between pulses and never spins, so this is safe."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))     # 0: the calling thread on Linux
        return "SCHED_FIFO 10"
    except (AttributeError, OSError):
        pass
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), -10)
        return "nice -10"
    except (AttributeError, OSError):
        return ""


def _close_everywhere() -> None:
    for output in list(_LIVE):
        try:
            output.close()
        except Exception:
            log.exception("haptics: closing at exit failed")


class _DeviceState:
    def __init__(self, device: HapticDevice) -> None:
        self.device = device
        self.sent = [0.0] * device.tactor_count      # what is on the wire
        self.duty = DutyGuard(device.tactor_count, device.limits.max_duty)
        self.dirty = True                            # send even if unchanged (after open, after all_off)
        self.retry_at_s = 0.0
        self.backoff_s = BACKOFF_START_S
        self.reopen_attempts = 0
        self.losses = 0
        self.reopening: threading.Thread | None = None


def outputs_list(outputs: Sequence[Mapping[str, Any]] | None, source: str) -> list[Mapping[str, Any]]:
    """A rig file's ``outputs:`` as a list (none: empty); OutputConfigError naming ``source`` when it is not one."""
    if outputs is None:
        return []
    if not isinstance(outputs, (list, tuple)):
        raise OutputConfigError(f"{source}: outputs must be a list of devices, e.g. "
                                f"[{{type: simulated_haptics, name: sleeve, tactors: 12}}], not {outputs!r}")
    return list(outputs)


def build_devices(outputs: Sequence[Mapping[str, Any]], source: str) -> list[HapticDevice]:
    """The devices of a rig's ``outputs:`` list, every entry validated; OutputConfigError naming ``source``."""
    devices = [build_device(entry, i, source) for i, entry in enumerate(outputs)]
    names = [d.name for d in devices]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise OutputConfigError(f"{source}: outputs: haptic devices named twice: {twice}; give each output its own "
                                f"'name'")
    return devices


class HapticOutput:
    """The rig's haptic devices and the thread that drives them. Build with `from_config`; `start`, then `submit`
    from the game; `close` at the end (every motor off)."""

    def __init__(self, devices: Sequence[HapticDevice], stall_s: float = STALL_S, queue_size: int = QUEUE_SIZE,
                 clock: Callable[[], float] = time.monotonic,
                 run_folder: str | os.PathLike[str] | None = None, realtime: bool = False) -> None:
        names = [d.name for d in devices]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise OutputConfigError(f"haptic devices named twice: {twice}; give each output its own 'name'")
        self.devices: list[HapticDevice] = list(devices)
        self.stall_s, self.queue_size, self.clock = stall_s, queue_size, clock
        self.run_folder = run_folder
        self.realtime = realtime             # ask the OS for real-time priority for the output thread
        self.realtime_granted = ""
        self.on_command: CommandListener | None = None
        self._states = {d.name: _DeviceState(d) for d in self.devices}
        self._scheduler = PulseScheduler()
        self._lock = threading.RLock()
        self._inbox: list[tuple[float, TactorCommand]] = []
        self._wake = threading.Event()
        self._closing = threading.Event()
        self._thread: threading.Thread | None = None
        self._generation = 0
        self._last_heartbeat_s: float | None = None
        self._stalled = False
        self._estop: str | None = None
        self._next_stop_poll_s = 0.0
        self._started = False
        self._closed = False
        self._registered: str | None = None
        self._warned: set[str] = set()
        self.onset_delays_s: deque[float] = deque(maxlen=LATE_WINDOW)
        self._counts = {"submitted": 0, "sent": 0, "dropped": 0, "rejected": 0, "late_skipped": 0, "stalls": 0,
                        "all_offs": 0, "refused_stopped": 0, "listener_errors": 0}
        self.last_all_off = ""

    # --- building -------------------------------------------------------------------------------------------
    @classmethod
    def from_config(cls, outputs: Sequence[Mapping[str, Any]] | None, source: str, **options: Any) -> HapticOutput:
        """The output of a rig file's ``outputs:`` list in this process (``source``: the file, for error
        messages). `haptics.rig_output.output_from_config` also decides whether it runs in a child process."""
        return cls(build_devices(outputs_list(outputs, source), source), **options)

    def device(self, name: str) -> HapticDevice:
        for d in self.devices:
            if d.name == name:
                return d
        raise KeyError(f"no haptic device named {name!r}; the rig has {[d.name for d in self.devices]}")

    # --- life cycle ----------------------------------------------------------------------------------------
    def start(self, thread: bool = True) -> None:
        """Open the devices (a missing one is reported lost and retried) and start the output thread (``thread``
        False: the caller runs `step` itself, on its own clock)."""
        if self._started:
            return
        self._started = True
        now = self.clock()
        for state in self._states.values():
            self._open(state, now, first=True)
        register_live(self)
        entry = register_output(os.getpid(), [d.describe() for d in self.devices], self.run_folder)
        self._registered = str(entry) if entry else None
        if thread:
            self._thread = threading.Thread(target=self._run, name="haptics-output", daemon=True)
            self._thread.start()

    def close(self) -> None:
        """Every motor off, the thread stopped, the devices closed. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self._closing.set()
        self._wake.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self.all_off("close")
        for device in self.devices:
            with device.io_lock:
                try:
                    device.close()
                except Exception as exc:
                    log.warning("haptics: closing %s: %s", device.name, exc)
        _LIVE.discard(self)
        if self._registered:
            try:
                os.unlink(self._registered)
            except OSError:
                pass

    def __enter__(self) -> HapticOutput:
        self.start()
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 tb: TracebackType | None) -> None:
        if kind is not None:
            self.all_off(f"crash: {kind.__name__}")
        self.close()

    # --- the game's calls -------------------------------------------------------------------------------------
    def submit(self, commands: Sequence[TactorCommand]) -> None:
        """Queue ``commands`` (thread-safe, never blocks). A command with ``start_s`` 0 starts as soon as the output
        thread takes it, for its whole duration; one with a start time that has entirely passed is skipped and
        counted (``late_skipped``)."""
        now = self.clock()
        with self._lock:
            if self._stalled:
                self._stalled = False
                self._last_heartbeat_s = now
                log.info("haptics: resumed after the frame-loop stall")
            if self._estop is not None:
                self._counts["refused_stopped"] += len(commands)
                return
            room = self.queue_size - len(self._inbox)
            if room < len(commands):
                self._counts["dropped"] += len(commands) - max(room, 0)
                commands = commands[:max(room, 0)]
            self._inbox.extend((now, c) for c in commands)
            self._counts["submitted"] += len(commands)
        self._wake.set()

    def all_off(self, reason: str) -> None:
        """Every motor of every device off at once, every pending pulse forgotten (from any thread)."""
        with self._lock:
            self._generation += 1
            self._inbox.clear()
            self._scheduler.clear()
            self._counts["all_offs"] += 1
            self.last_all_off = reason
        for state in self._states.values():
            device = state.device
            with device.io_lock:
                state.sent = [0.0] * device.tactor_count
                if device.lost or not device.is_open:
                    continue
                try:
                    device.all_off()
                except Exception as exc:
                    self._lose(state, self.clock(), exc)
        if reason != "close":
            log.info("haptics: all off (%s)", reason)
        self._wake.set()

    def heartbeat(self, now_s: float | None = None) -> None:
        """The frame loop is alive (call every frame). ``now_s`` is the game's time, for the record only: the
        stall is judged on the output's own clock."""
        self._last_heartbeat_s = self.clock()

    def state(self) -> dict[str, list[float]]:
        """Each device's current intensities, as on the wire (for the HUD)."""
        with self._lock:
            return {name: list(s.sent) for name, s in self._states.items()}

    def stats(self) -> dict[str, Any]:
        with self._lock:
            delays = sorted(self.onset_delays_s)
            out: dict[str, Any] = dict(self._counts)
            out.update({
                "pending": len(self._scheduler) + len(self._inbox),
                "merged": self._scheduler.merged,
                "duty_limited": sum(s.duty.limited for s in self._states.values()),
                "stalled": self._stalled, "stopped": self._estop, "realtime": self.realtime_granted,
                "last_all_off": self.last_all_off,
                "lost": [n for n, s in self._states.items() if s.device.lost],
                "reopen_attempts": {n: s.reopen_attempts for n, s in self._states.items()},
                "onset_delay_p99_ms": round(1000 * delays[int(0.99 * (len(delays) - 1))], 3) if delays else None,
                "devices": {n: s.device.stats() for n, s in self._states.items()},
            })
        return out

    # --- the output thread ------------------------------------------------------------------------------------
    def _run(self) -> None:
        if self.realtime:
            self.realtime_granted = _raise_priority()
        busy_turns = 0
        while not self._closing.is_set():
            self._wake.clear()
            try:
                due = self.step()
            except Exception:            # never let the thread die with motors on
                log.exception("haptics: output thread error; all off")
                self.all_off("output thread error")
                due = self.clock() + MAX_SLEEP_S
            wait = min(MAX_SLEEP_S, due - self.clock())
            if wait > 0:
                busy_turns = 0
                self._wake.wait(wait)
            else:
                busy_turns += 1
                if busy_turns > 100:     # something keeps being due: never spin (least of all at real-time priority)
                    time.sleep(0.001)

    def step(self, now_s: float | None = None) -> float:
        """One turn of the output thread at ``now_s`` (the output's clock by default); when the next is due."""
        now = self.clock() if now_s is None else now_s
        with self._lock:
            self._take_inbox(now)
            stop = None
            if now >= self._next_stop_poll_s:
                self._next_stop_poll_s = now + STOP_POLL_S
                stop = self._check_stop_flag()
            if (self._last_heartbeat_s is not None and not self._stalled
                    and now - self._last_heartbeat_s > self.stall_s):
                self._stalled = True
                self._counts["stalls"] += 1
                stall = True
            else:
                stall = False
        if stop is not None:
            self.all_off(f"emergency stop: {stop}")
        if stall:
            self.all_off(f"frame loop stalled for more than {self.stall_s:g} s")
        with self._lock:
            generation = self._generation
            started = self._scheduler.advance(now)
            plans = []
            for state in self._states.values():
                device = state.device
                if device.lost:
                    continue
                wanted = self._scheduler.levels(device.name, device.tactor_count)
                levels = state.duty.apply(now, wanted)
                plans.append((state, levels))
        sent_devices = set()
        for state, levels in plans:
            device = state.device
            with device.io_lock:
                if generation != self._generation or device.lost:
                    continue
                try:
                    if levels != state.sent or state.dirty:
                        device.send(dict(enumerate(levels)))
                        state.sent, state.dirty = levels, False
                    device.tick(now)
                    sent_devices.add(device.name)
                except Exception as exc:
                    self._lose(state, now, exc)
        for state in self._states.values():
            if state.device.lost and now >= state.retry_at_s and state.reopening is None:
                if self._thread is None:         # stepped by a test: in line
                    self._open(state, now)
                else:                            # a slow open (a silent port, a Player not answering) must not
                    state.retry_at_s = float("inf")    # hold the other devices' pulses up
                    state.reopening = threading.Thread(target=self._reopen, args=(state,), daemon=True,
                                                       name=f"haptics-reopen-{state.device.name}")
                    state.reopening.start()
        self._report(started, sent_devices, now)
        with self._lock:
            due = min(self._scheduler.next_change_s(), self._next_stop_poll_s, now + MAX_SLEEP_S)
            if self._last_heartbeat_s is not None and not self._stalled:
                due = min(due, self._last_heartbeat_s + self.stall_s + 1e-3)
            for state in self._states.values():
                if state.device.lost:
                    due = min(due, state.retry_at_s)
                else:
                    due = min(due, state.device.next_tick_s(), state.duty.next_check_s(now, state.sent))
        return due

    def _take_inbox(self, now: float) -> None:
        inbox, self._inbox = self._inbox, []
        for _, c in inbox:
            state = self._states.get(c.device)
            if state is None or c.tactor >= state.device.tactor_count:
                self._counts["rejected"] += 1
                why = (f"no haptic device {c.device!r} in the rig (it has {sorted(self._states)})" if state is None
                       else f"{c.device!r} has tactors 0..{state.device.tactor_count - 1}, not {c.tactor}")
                if why not in self._warned:
                    self._warned.add(why)
                    log.warning("haptics: command dropped: %s", why)
                continue
            start = c.start_s or now       # "now": when the thread takes it, so a busy moment never shortens it
            end = start + c.duration_ms / 1000.0
            if end <= now:
                self._counts["late_skipped"] += 1
                continue
            level = state.device.limits.clamp(c.tactor, c.intensity)
            self._scheduler.add(Pulse(c.device, c.tactor, level, start, end, c.mode, c.duration_ms,
                                      cut=level <= 0.0))

    def _check_stop_flag(self) -> str | None:
        """Poll the emergency-stop flag (under the lock); the reason when it was just raised."""
        reason = stop_requested(self.run_folder)
        if reason is not None and self._estop is None:
            self._estop = reason
            log.warning("haptics: emergency stop (%s); `python -m haptics stop --release` lifts it", reason)
            return reason
        if reason is None and self._estop is not None:
            log.warning("haptics: emergency stop released")
            self._estop = None
        return None

    def _report(self, started: list[Pulse], sent_devices: set[str], now: float) -> None:
        listener = self.on_command
        for pulse in started:
            if pulse.device not in sent_devices:
                continue
            self._counts["sent"] += 1
            self.onset_delays_s.append(max(0.0, now - pulse.start_s))
            if listener is None:
                continue
            wire = self._states[pulse.device].sent
            level = min(pulse.intensity, wire[pulse.tactor]) if pulse.tactor < len(wire) else 0.0   # 0: duty-held
            try:
                listener(now, pulse.device, pulse.tactor, level, pulse.duration_ms, pulse.mode)
            except Exception as exc:
                self._counts["listener_errors"] += 1
                if "listener" not in self._warned:
                    self._warned.add("listener")
                    log.warning("haptics: on_command failed (%s); further failures are only counted", exc)

    # --- lost and found ------------------------------------------------------------------------------------
    def _lose(self, state: _DeviceState, now: float, exc: BaseException) -> None:
        device = state.device
        error = f"{type(exc).__name__}: {exc}"
        again = device.lost and error == device.last_error       # a reopen failing as before: not news
        device.lost, device.last_error = True, error
        state.losses += 1
        state.retry_at_s = now + state.backoff_s
        (log.debug if again else log.warning)("haptics: %s lost (%s); reopening in %.1f s", device.name, error,
                                               state.backoff_s)
        state.backoff_s = min(BACKOFF_MAX_S, state.backoff_s * 2)
        with self._lock:
            self._scheduler.clear(device.name)
        try:
            device.close()
        except Exception:
            pass

    def _reopen(self, state: _DeviceState) -> None:
        try:
            self._open(state, self.clock())
        finally:
            state.reopening = None
            self._wake.set()

    def _open(self, state: _DeviceState, now: float, first: bool = False) -> None:
        device = state.device
        if not first:
            state.reopen_attempts += 1
        with device.io_lock:
            try:
                device.open()
            except Exception as exc:
                self._lose(state, now, exc)
                return
            if device.lost:
                log.info("haptics: %s reopened", device.name)
            device.lost, device.last_error = False, ""
            state.backoff_s = BACKOFF_START_S
            state.sent = [0.0] * device.tactor_count
            state.dirty = True

