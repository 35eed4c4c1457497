"""Moved to `input_plugins.devices.gmobilab`; this name stays for installs whose ``gmobilab`` entry point still
points here."""
from input_plugins.devices.gmobilab.driver import GMobilabSource

__all__ = ["GMobilabSource"]
