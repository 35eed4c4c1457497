"""Moved to `input_plugins.devices.hydra`; this name stays for installs whose ``hydra`` entry point still points
here."""
from input_plugins.devices.hydra.driver import HydraSource

__all__ = ["HydraSource"]
