"""Skeleton capture, calibration and replay as one service: what the calibration scene asks for.

The host builds it with the rig's capture (a marker stream, or the simulated patient's gym motion), so the scene
never looks into the input graph; the scene opens one session per visit and closes it when it leaves::

    from input_plugins.capture import SimulatedCapture
    service = CalibrationService(lambda seconds, seed: SimulatedCapture(seed=seed, seconds=seconds))
    session = service.open("P-0042", seconds=20.0, trials=3)
    session.start_trial()                   # then session.update(dt_s) every frame, until session.finished
    session.best(), session.replay(session.best())
    session.accept(profile_folder)          # the suggested skeleton, stored with the profile
    session.close()
"""
from __future__ import annotations

from collections.abc import Callable

from game.calibration_session import TRIAL_S, TRIALS, CalibrationSession, Capture

#: (seconds of a take, the simulated body's seed) -> a fresh capture
CaptureFactory = Callable[[float, int], Capture]


def body_seed(patient: str) -> int:
    """The simulated body a patient ID stands for: the same person on every visit.

    >>> body_seed("demo")
    421
    """
    return sum(ord(c) for c in patient)


class CalibrationService:
    """Opens calibration sessions on the capture the host chose; ``source`` says which (for the log)."""

    def __init__(self, capture_for: CaptureFactory, source: str = "simulated tracker") -> None:
        self._capture_for = capture_for
        self.source = source

    def open(self, patient: str, seconds: float = TRIAL_S, trials: int = TRIALS) -> CalibrationSession:
        """A session of ``trials`` takes of ``seconds`` each, for ``patient`` (their simulated body, when simulated)."""
        return CalibrationSession(self._capture_for(seconds, body_seed(patient)), trials=trials)
