"""The speech recogniser's tuning set, and the fit of its per-word thresholds on it.

Nothing here is scored by the benchmark (``bench/speech.py``): other espeak-ng voices (no "en", "en-gb",
"en-us", "en+m3", "en+f3"), other rates (125, 150, 190, 230 words a minute, not 140, 175, 210), other near
words and other sentences (none of "light", "top", "leg", "no", "lift", "hello", ...), other noise levels,
gains and noise seeds. The fit keeps, per command, the two thresholds (log-likelihood ratio per frame
against the phone loop and against the near words) that recognise the most of that command while
giving at most its share of false commands (the issue's targets, 1 in 48 near-word and 1 in 96 other
utterances, as rates, shared out between the four words), then sits in the middle of the gap to the
nearest rejected utterance so that a small shift in the voices does not flip a decision.

    python -m bench.speech_tuning            # the tuning set's figures with the current thresholds (JSON)
    python -m bench.speech_tuning --write    # refit, write input_plugins/plugins/speech_thresholds.py
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from input_plugins.plugins.speech import CommandSpotter
from input_plugins.plugins.speech_recogniser import COMMANDS
from input_plugins.plugins.speech_thresholds import THRESHOLDS, Threshold

VOICES = ["en-gb-scotland", "en-gb-x-rp", "en-029", "en-us-nyc", "en-gb-x-gbcwmd", "en-us+m7", "en+f2", "en+m1",
          "en-us+f4", "en+m6"]
RATES = [125, 150, 190, 230]
NEAR = ["lest", "let", "loft", "theft", "lag", "log", "bright", "fight", "ride", "rate", "white", "night", "might",
        "tight", "rice", "step", "stock", "spot", "shop", "stomp", "stops", "drop", "so", "low", "though", "toe",
        "show", "goal", "grow", "oh", "goat", "ago"]
OTHER = ["turn left please", "I want to go home", "don't stop me now", "the right answer", "thank you",
         "good morning", "what time is it", "I am tired", "seven", "water", "okay", "maybe later", "coffee",
         "where are we", "four five six"]
NOISE_RMS = (30.0, 80.0)
GAINS = (1.0, 0.5)
# The targets as rates (at most 1 false command in 48 near-word and in 96 other utterances),
# shared out equally between the four words.
MAX_FALSE_NEAR_RATE = 1 / 48
MAX_FALSE_OTHER_RATE = 1 / 96
THRESHOLDS_PY = Path(__file__).resolve().parents[1] / "input_plugins" / "plugins" / "speech_thresholds.py"


@dataclass(frozen=True)
class Case:
    text: str
    voice: str
    rate: int
    noise_rms: float
    gain: float
    seed: int

    @property
    def kind(self) -> str:
        return "command" if self.text in COMMANDS else "near" if self.text in NEAR else "other"


def cases() -> list[Case]:
    """Every utterance of the tuning set; noise, gain and seed vary with the case, never one seed for all."""
    found = []
    for voice in VOICES:
        for rate in RATES:
            for i, text in enumerate(list(COMMANDS) + NEAR + OTHER):
                found.append(Case(text, voice, rate, NOISE_RMS[(i + rate) % 2], GAINS[(i // 2 + rate) % 2],
                                  seed=1000 + 7 * i + rate))
    return found


def collect(all_cases: list[Case], progress: bool = True) -> list[dict]:
    """Decode every case; one record per decoded utterance with its ratios (the thresholds do not matter)."""
    from bench.speech import in_room, say
    from input_plugins.plugins.speech_recogniser import CommandRecogniser
    recogniser = CommandRecogniser({w: Threshold(-math.inf, -math.inf) for w in COMMANDS})
    records = []
    iterator = all_cases
    if progress:
        from tqdm import tqdm
        iterator = tqdm(all_cases, desc="speech tuning set", file=sys.stderr)
    for case in iterator:
        word = say(case.text, case.voice, case.rate)
        audio, _ = in_room(word * case.gain, case.noise_rms, case.seed)
        spotter = CommandSpotter(recogniser=recogniser)
        spotter.process(audio)
        spotter.flush()
        for verdict in spotter.verdicts:
            records.append({"case": case, "best": verdict.best, "phone": verdict.llr_phone, "near": verdict.llr_near})
        if not spotter.verdicts:
            records.append({"case": case, "best": None, "phone": -math.inf, "near": -math.inf})
    recogniser.close()
    return records


def _accepted(record: dict, thresholds: dict[str, Threshold]) -> bool:
    best = record["best"]
    if best is None:
        return False
    threshold = thresholds[best]
    return record["phone"] >= threshold.phone and record["near"] >= threshold.near


def evaluate(records: list[dict], thresholds: dict[str, Threshold]) -> dict:
    """The figures the benchmark reports, on the tuning set."""
    by_case: dict[Case, list[str]] = {}
    for record in records:
        words = by_case.setdefault(record["case"], [])
        if _accepted(record, thresholds):
            words.append(record["best"])
    hits = {w: 0 for w in COMMANDS}
    trials = {w: 0 for w in COMMANDS}
    false = {"near": 0, "other": 0}
    counted = {"near": 0, "other": 0}
    for case, words in by_case.items():
        if case.kind == "command":
            trials[case.text] += 1
            hits[case.text] += words == [case.text]
        else:
            counted[case.kind] += 1
            false[case.kind] += len(words)
    return {"recognised": {w: f"{hits[w]}/{trials[w]}" for w in COMMANDS},
            "false_commands_near_words": f"{false['near']}/{counted['near']} utterances",
            "false_commands_other_words": f"{false['other']}/{counted['other']} utterances"}


def fit(records: list[dict]) -> dict[str, Threshold]:
    counts = {kind: len({r["case"] for r in records if r["case"].kind == kind}) for kind in ("near", "other")}
    budget = {"near": int(MAX_FALSE_NEAR_RATE * counts["near"] / len(COMMANDS)),
              "other": int(MAX_FALSE_OTHER_RATE * counts["other"] / len(COMMANDS))}
    fitted = {}
    for word in COMMANDS:
        mine = [r for r in records if r["best"] == word and math.isfinite(r["phone"]) and math.isfinite(r["near"])]
        positive = np.array([(r["phone"], r["near"]) for r in mine if r["case"].text == word]).reshape(-1, 2)
        negatives = {kind: np.array([(r["phone"], r["near"]) for r in mine
                                     if r["case"].text != word and r["case"].kind in (kind, "command")
                                     and (kind == "near" or r["case"].kind == "other")]).reshape(-1, 2)
                     for kind in ("near", "other")}
        if not len(positive):
            fitted[word] = THRESHOLDS[word]
            continue
        best: tuple | None = None
        for phone in np.unique(positive[:, 0]):
            for near in np.unique(positive[:, 1]):
                false = {kind: int(((n[:, 0] >= phone) & (n[:, 1] >= near)).sum()) for kind, n in negatives.items()}
                if any(false[kind] > budget[kind] for kind in false):
                    continue
                hits = int(((positive[:, 0] >= phone) & (positive[:, 1] >= near)).sum())
                key = (hits, -sum(false.values()), phone + near)
                if best is None or key > best[0]:
                    best = (key, phone, near)
        if best is None:
            fitted[word] = THRESHOLDS[word]
            continue
        _, phone, near = best
        negative = np.concatenate(list(negatives.values()))
        fitted[word] = Threshold(_midway(phone, negative[:, 0], positive[:, 0]),
                                 _midway(near, negative[:, 1], positive[:, 1]))
    return fitted


def _midway(threshold: float, negative: np.ndarray, positive: np.ndarray) -> float:
    """Halfway between the lowest accepted positive at ``threshold`` and the highest value below it."""
    below = np.concatenate([negative[negative < threshold], positive[positive < threshold]])
    if not len(below):
        return round(float(threshold) - 1.0, 2)
    return round(float((threshold + below.max()) / 2), 2)


def write_thresholds(thresholds: dict[str, Threshold], figures: dict) -> None:
    text = THRESHOLDS_PY.read_text(encoding="utf-8")
    head = text[: text.index("THRESHOLDS: dict")]
    body = "THRESHOLDS: dict[str, Threshold] = {\n"
    body += "".join(f'    "{w}": Threshold(phone={t.phone!r}, near={t.near!r}),\n' for w, t in thresholds.items())
    body += "}\n\n# The tuning set's figures with these thresholds (python -m bench.speech_tuning).\n"
    body += f"TUNING: dict = {json.dumps(figures, indent=4)}\n"
    THRESHOLDS_PY.write_text(head + body, encoding="utf-8")


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.speech_tuning", description=__doc__.split("\n")[0])
    parser.add_argument("--write", action="store_true", help="refit and write speech_thresholds.py")
    args = parser.parse_args(argv)
    records = collect(cases())
    thresholds = fit(records) if args.write else THRESHOLDS
    figures = evaluate(records, thresholds)
    if args.write:
        write_thresholds(thresholds, figures)
    print(json.dumps({"thresholds": {w: t._asdict() for w, t in thresholds.items()}, "tuning_set": figures},
                     indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
