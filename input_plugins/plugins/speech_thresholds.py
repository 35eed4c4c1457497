"""Per-word acceptance thresholds of the speech recogniser, written by ``python -m bench.speech_tuning``.

A command is accepted when the classifier (``speech_classifier``) finds it the most probable class and
its probability is at least ``probability``. The values were fitted on the tuning set of
``bench/speech_tuning.py`` only (other voices, rates, words and noise than the benchmark's), on the
probabilities of voices and words held out of the model's training (cross-validation by voice and by
word), not on the model's own training utterances; ``TUNING`` keeps that fit's own figures.
"""
from __future__ import annotations

from typing import NamedTuple


class Threshold(NamedTuple):
    probability: float


THRESHOLDS: dict[str, Threshold] = {
    "left": Threshold(probability=0.9845),
    "right": Threshold(probability=0.9435),
    "stop": Threshold(probability=0.9801617291389966),
    "go": Threshold(probability=0.9223),
}

# The tuning set's figures with these thresholds, on voices and words held out of the model's
# training (python -m bench.speech_tuning --write).
TUNING: dict = {
    "recognised": {
        "left": "33/60",
        "right": "35/60",
        "stop": "34/60",
        "go": "35/60"
    },
    "false_commands_near_words": "93/4470 utterances",
    "false_commands_other_words": "5/1800 utterances"
}
