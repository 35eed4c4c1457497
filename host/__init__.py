"""The host: the one place the game is put together, at the top of the layers.

It loads the rig (or the ``--connect`` client), taps the recorders on the input graph, picks the calibration
capture, finds the simulated patient's controls, and hands them with the scenes to the game shell::

    from game.app import AppOptions
    from host import build_app

    app = build_app(AppOptions(headless=True, autoplay=True, screenshots=Path("shots")))
    app.run()

Nothing below imports it: `game` sees the input layer only as the bus and what the host hands in.
"""
from host.build import build_app, build_inputs

__all__ = ["build_app", "build_inputs"]
