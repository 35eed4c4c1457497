"""Per-word acceptance thresholds of the speech recogniser, written by ``python -m bench.speech_tuning``.

A command is accepted when the classifier (``speech_classifier``) finds it the most probable class and
its probability is at least ``probability``. The values were fitted on the tuning set of
``bench/speech_tuning.py`` only (other voices, rates, words and noise than the benchmark's), on the
probabilities of voices held out of the model's training (cross-validation by voice), not on the
model's own training utterances; ``TUNING`` keeps that fit's own figures.
"""
from __future__ import annotations

from typing import NamedTuple


class Threshold(NamedTuple):
    probability: float


THRESHOLDS: dict[str, Threshold] = {
    "left": Threshold(probability=0.9775),
    "right": Threshold(probability=0.9716),
    "stop": Threshold(probability=0.9349),
    "go": Threshold(probability=0.9478),
}

# The tuning set's figures with these thresholds, on voices held out of the model's training
# (python -m bench.speech_tuning --write).
TUNING: dict = {
    "recognised": {
        "left": "32/60",
        "right": "32/60",
        "stop": "45/60",
        "go": "31/60"
    },
    "false_commands_near_words": "39/2490 utterances",
    "false_commands_other_words": "0/450 utterances"
}
