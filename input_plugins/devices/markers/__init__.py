"""Marker sources (``marker_source``): ``source`` (the rig type, one class per transport), ``file``, ``stream``
(Magupta points over UDP or TCP, codec in ``points``) and ``twin`` (a loopback sender of a simulated walk).
QTM and NatNet have folders of their own (`input_plugins.devices.qtm`, `input_plugins.devices.natnet`)."""

# Every transport's class, imported so that it registers its ``source:`` with `MarkerSource` (see its __new__).
from input_plugins.devices.markers import file, stream  # noqa: E402,F401
from input_plugins.devices.natnet import source as natnet_source  # noqa: E402,F401
from input_plugins.devices.qtm import source as qtm_source  # noqa: E402,F401
