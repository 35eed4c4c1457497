"""What the serial amplifiers share: the port they read, its probe, and the silence that makes a device lost.

>>> watch = Silence("gmobilab", "/dev/rfcomm0", silence_s=1.0)
>>> watch.heard(b"", now_s=0.0); watch.heard(b"\\x01", now_s=0.9); watch.heard(b"", now_s=1.5)
>>> try:
...     watch.heard(b"", now_s=2.0)
... except ConnectionError as error:
...     print(error)
gmobilab: no data from /dev/rfcomm0 for 1 s
"""
from __future__ import annotations

from typing import Any, Protocol

from input_plugins.devices.twin import PtyTwin, SerialTwin
from input_plugins.node import NodeError, Source


class SerialPort(Protocol):
    """The part of pyserial's port the drivers use (a twin in memory offers the same)."""

    def read(self, size: int) -> bytes: ...

    def write(self, data: bytes) -> int | None: ...

    def close(self) -> None: ...

    def reset_input_buffer(self) -> None: ...

    def send_break(self, duration: float = 0.25) -> None: ...


def open_serial(url: str, **settings: Any) -> SerialPort:
    """A serial port, Bluetooth serial port, pseudo-terminal or ``socket://host:port``, non-blocking."""
    import serial
    port: SerialPort = serial.serial_for_url(url, timeout=0, **settings)
    return port


def serial_probe() -> str:
    """What ``python -m input_plugins list`` says of a serial amplifier (shared by the serial drivers)."""
    try:
        import serial  # noqa: F401
    except ImportError:
        return "library missing: pyserial"
    return "usable when its serial port is given (no auto-detection)"


class SerialAmplifier(Source):
    """What a serial amplifier's node shares: its ``port`` is required unless it talks to its ``twin``, and the
    probe that ``python -m input_plugins list`` shows. Subclasses declare both in ``params``."""

    @classmethod
    def validate_config(cls, config: dict[str, Any]) -> dict[str, Any]:
        values = super().validate_config(config)
        if not values["port"] and not values["twin"]:
            raise NodeError(f"{cls.type_name}: parameter 'port' is required ({cls.params['port'].description})")
        return values

    @classmethod
    def probe(cls) -> str:
        return serial_probe()


class Silence:
    """A device silent for ``silence_s`` raises ConnectionError, so the graph marks it lost (and reopens it with
    backoff) and the game logs the gap: nothing is invented to fill it."""

    def __init__(self, type_name: str, port_name: str, silence_s: float) -> None:
        self.type_name, self.port_name, self.silence_s = type_name, port_name, silence_s
        self.last_data_s: float | None = None

    def heard(self, data: bytes, now_s: float) -> None:
        if data or self.last_data_s is None:
            self.last_data_s = now_s
        elif now_s - self.last_data_s > self.silence_s:
            raise ConnectionError(f"{self.type_name}: no data from {self.port_name} for {self.silence_s:g} s")


class PtyTwinPort:
    """A real serial port (pyserial, raw mode) on a twin served behind a pseudo-terminal; closing the port stops
    the twin. What a driver given ``twin: true`` opens instead of the device."""

    def __init__(self, twin: SerialTwin, **settings: Any) -> None:
        self.twin = twin
        self.pty = PtyTwin(twin)
        self.name = self.pty.port
        try:
            self.port = open_serial(self.name, **settings)
        except Exception:
            self.pty.stop()
            raise

    def read(self, size: int) -> bytes:
        return self.port.read(size)

    def write(self, data: bytes) -> int | None:
        return self.port.write(data)

    def reset_input_buffer(self) -> None:
        self.port.reset_input_buffer()

    def send_break(self, duration: float = 0.25) -> None:
        self.port.send_break(duration)

    def close(self) -> None:
        try:
            self.port.close()
        finally:
            self.pty.stop()
