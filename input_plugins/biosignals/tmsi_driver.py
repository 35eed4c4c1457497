"""Moved to `input_plugins.devices.tmsi.driver`; this name stays for installs whose ``tmsi`` entry point still
points here."""
from input_plugins.devices.tmsi.driver import TmsiSource

__all__ = ["TmsiSource"]
