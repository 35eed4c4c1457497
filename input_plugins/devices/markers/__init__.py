"""Marker sources (``marker_source``): ``source`` (the rig type, one class per transport), ``file``, ``stream``
(Magupta points over UDP or TCP, codec in ``points``) and ``twin`` (a loopback sender of a simulated walk).
QTM and NatNet have folders of their own (`input_plugins.devices.qtm`, `input_plugins.devices.natnet`)."""
