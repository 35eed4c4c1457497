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
    "left": Threshold(probability=0.9137),
    "right": Threshold(probability=0.9345),
    "stop": Threshold(probability=0.9511),
    "go": Threshold(probability=0.9399),
}

# The tuning set's figures with these thresholds, on voices and words held out of the model's
# training (python -m bench.speech_tuning --write).
TUNING: dict = {
    "recognised": {
        "left": "87/122",
        "right": "87/122",
        "stop": "86/122",
        "go": "85/122"
    },
    "false_commands_near_words": "188/9089 utterances",
    "false_commands_other_words": "23/3660 utterances"
}
