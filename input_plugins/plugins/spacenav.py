"""Moved to `input_plugins.devices.spacenav`; this name stays for installs whose ``spacenav`` and
``spacenav_hid`` entry points still point here."""
from input_plugins.devices.spacenav.driver import SpaceNavHidSource, SpaceNavSocketSource

__all__ = ["SpaceNavHidSource", "SpaceNavSocketSource"]
