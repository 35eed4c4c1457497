"""The input layer: devices feed sources, filters derive named signals, the game reads the signal bus.

This package never imports Panda3D: it is a library that also runs in a notebook or a separate process.

>>> from input_plugins.bus import SignalBus
>>> bus = SignalBus(clock=lambda: 10.0)
>>> bus.publish("gait.speed_kmh", 3.2)
>>> bus.value("gait.speed_kmh")
3.2
"""
