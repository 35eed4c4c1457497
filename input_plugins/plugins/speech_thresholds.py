"""Per-word acceptance thresholds of the speech recogniser, written by ``python -m bench.speech_tuning``.

Each command is accepted when its log-likelihood ratio per frame against the free phone loop is at least
``phone`` and against the best near word at least ``near`` (see ``speech_recogniser``). The values were
fitted on the tuning set of ``bench/speech_tuning.py`` only (other voices, rates, words and noise than the
benchmark's); ``TUNING`` keeps that fit's own figures.
"""
from __future__ import annotations

from typing import NamedTuple


class Threshold(NamedTuple):
    phone: float
    near: float


THRESHOLDS: dict[str, Threshold] = {
    "left": Threshold(phone=3.05, near=-1.88),
    "right": Threshold(phone=12.69, near=-1.57),
    "stop": Threshold(phone=-8.8, near=-5.29),
    "go": Threshold(phone=1.97, near=-5.43),
}

# The tuning set's figures with these thresholds (python -m bench.speech_tuning).
TUNING: dict = {
    "recognised": {
        "left": "10/40",
        "right": "22/40",
        "stop": "13/40",
        "go": "14/40"
    },
    "false_commands_near_words": "21/1280 utterances",
    "false_commands_other_words": "1/600 utterances"
}
