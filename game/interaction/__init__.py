"""Body-driven selection and manipulation (reference 6.5.2.5): VirtualHand, GoGo, Aperture and HOMER, dwell selection.

A pure library (numpy only, no Panda3D) so the benchmark and the tests run without a window::

    >>> import numpy as np
    >>> from game.interaction import BodyFrame, DwellSelector, Target, make_technique
    >>> technique = make_technique("gogo")
    >>> dwell = DwellSelector(dwell_s=1.0)
    >>> body = BodyFrame(head_m=[0, 0, 1.6], shoulder_m=[0.2, 0, 1.45], hand_m=[0.2, 0.3, 1.45], time_s=0.0)
    >>> play = Target("play_again", centre_m=np.array([0.2, 0.3, 1.45]), radius_m=0.1)
    >>> technique.hovered(body, [play])
    'play_again'
    >>> [dwell.update(technique.hovered(body, [play]), 0.1) for _ in range(11)][-1]
    'play_again'

See docs/interaction.md for the techniques, their parameters and the benchmark.
"""
from game.interaction.body import BodyFrame, Target, body_from_signals, torso_m
from game.interaction.dwell import DwellSelector
from game.interaction.filters import OneEuroFilter
from game.interaction.techniques import TECHNIQUES, Aperture, GoGo, Homer, Technique, VirtualHand, make_technique

__all__ = ["BodyFrame", "Target", "body_from_signals", "torso_m", "DwellSelector", "OneEuroFilter", "TECHNIQUES",
           "Technique", "VirtualHand", "GoGo", "Aperture", "Homer", "make_technique"]
