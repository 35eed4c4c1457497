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
    "left": Threshold(probability=0.9505),
    "right": Threshold(probability=0.9429),
    "stop": Threshold(probability=0.9744),
    "go": Threshold(probability=0.9345),
}

# The tuning set's figures with these thresholds, on voices held out of the model's training
# (python -m bench.speech_tuning --write).
TUNING: dict = {
    "recognised": {
        "left": "36/60",
        "right": "35/60",
        "stop": "39/60",
        "go": "33/60"
    },
    "false_commands_near_words": "51/2490 utterances",
    "false_commands_other_words": "0/450 utterances"
}
