"""The speech recogniser's tuning set, and the fit of its classifier and per-word thresholds on it.

Nothing here is scored by the benchmark (``bench/speech.py``): other voices (no "en", "en-gb", "en-us",
nor any voice with the variants +m3 or +f3 of the benchmark's "en+m3" and "en+f3"), other rates (125,
150, 190, 230 words a minute, not 140, 175, 210), other near words and other sentences (none of "light",
"top", "leg", "no", "lift", "hello", ..., nor a word that sounds like one of them), other noise levels,
gains and noise seeds. The voices are of two kinds of synthesis (``VOICES``): espeak-ng's formant voices,
every English dialect with a spread of its variants (``ESPEAK_VOICES``: sexes, the klatt voices, croak,
whisper and the named ones), each heard at a pitch of its own; and MBROLA's diphone voices
(``MBROLA_VOICES``), cut from recordings of real speakers, spoken through espeak-ng. The benchmark's
four voices are all of the first kind, but a classifier that has heard only that kind learns its
voices, not the words (fitted on twenty of them, it recognised "left" 9 times of 12 in four others).
The near words are the ones chosen by hand (``NEAR``, ``NASAL``) and, from the dictionary's words one
phone edit away from a command, the common English ones (``NEIGHBOURS``): the classifier must learn a
command from everything that is nearly it.

The fit (``--write``) trains the classifier (``speech_classifier``: a logistic model, a small network, or
the mean of their probabilities, over the sound and pocketsphinx's ratios) on every tuning utterance and its
speed-perturbed copies (``PERTURBATIONS``), and sets each command's probability threshold on out-of-fold
probabilities: each utterance's from a model trained without its voice *and*, for a word that is no command,
without its word (``fold_split``: five voice folds times five word groups, homophones and texts sharing a
word in one group), as the benchmark's voices and near words are unheard. The threshold recognises the most
of that command while giving at most its share of false commands (the issue's targets, 1 in 48 near-word and
1 in 96 other utterances, as rates, shared out between the four words), then sits in the middle of the gap
to the nearest rejected utterance so that a small shift in the voices does not flip a decision. The figures
it stores (``TUNING``) are those out-of-fold ones; ``--compare`` gives them for each model and names the one
that recognises the most commands there (see MODELS for the rule the bundled model is chosen by: the
bundled one is still the logistic model fitted on the first twenty espeak-ng voices, voices held out; its
refit on this broader set did worse on the benchmark).

The MBROLA voices need the Debian packages ``mbrola`` and ``mbrola-us1``, ``mbrola-us2``, ``mbrola-us3``,
``mbrola-en1`` (in Debian's contrib and non-free sections); a decode that needs one that is missing stops
with the package's name. Decodes already in ``--cache`` need neither.

    python -m bench.speech_tuning            # the tuning set's figures with the bundled model (JSON)
    python -m bench.speech_tuning --write    # refit, write speech_classifier_weights.py and speech_thresholds.py
    python -m bench.speech_tuning --write --cache /tmp/speech-decodes   # keep the decodes for the next fit
    python -m bench.speech_tuning --write --model neural   # the network alone (not the bundled one)
    python -m bench.speech_tuning --compare --cache /tmp/speech-decodes  # each model's held-out figures, the choice
    python -m bench.speech_tuning --compare --compare-models logistic --cache /tmp/speech-decodes   # one model's
"""
from __future__ import annotations

import argparse
import json
import math
import pickle
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import astuple, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from input_plugins.plugins.speech import CommandSpotter
from input_plugins.plugins.speech_classifier import (
    CLASSES,
    NONE,
    RULES,
    Classifier,
    CombinedModel,
    LogisticModel,
    NeuralModel,
    verdict_features,
)
from input_plugins.plugins.speech_recogniser import COMMANDS
from input_plugins.plugins.speech_thresholds import THRESHOLDS, TUNING, Threshold

# espeak-ng's voices: every English dialect it has with variants of each kind. The first twenty were
# the tuning set until 2026-12-18. The rest deal the variants not used by those out over the eight
# dialects in turn (m8, klatt2-6, croak, whisper, whisperf, then the named ones), less those that
# pocketsphinx's command grammar could not tell apart: of the four commands at 150 words a minute, fewer
# than three decoded as themselves (chance is one), which is a voice that does not say the words, not a
# hard one (en-029+Lee, en-gb-x-gbclan+norbert, en+travis, en-us+zac, en-gb-x-rp+shelby). None is a
# benchmark voice or carries its +m3 or +f3.
ESPEAK_VOICES = ["en-gb-scotland", "en-gb-x-rp", "en-029", "en-us-nyc", "en-gb-x-gbcwmd", "en-us+m7", "en+f2",
                 "en+m1", "en-us+f4", "en+m6",
                 "en-gb-x-gbclan", "en-gb-x-rp+f1", "en-gb-scotland+f5", "en-029+f4", "en-us-nyc+m2", "en+klatt",
                 "en-us+m5", "en+f5", "en-gb-x-gbcwmd+f2", "en-us+m4",
                 "en-gb-scotland+m8", "en-gb-x-gbclan+klatt2", "en-gb-x-rp+klatt3", "en-gb-x-gbcwmd+klatt4",
                 "en-029+klatt5", "en-us-nyc+klatt6", "en+croak", "en-us+whisper",
                 "en-gb-scotland+whisperf", "en-gb-x-gbclan+Andy", "en-gb-x-rp+Annie", "en-gb-x-gbcwmd+Gene",
                 "en-us-nyc+Michael", "en+aunty", "en-us+edward", "en-gb-scotland+max", "en-gb-x-rp+quincy",
                 "en-gb-x-gbcwmd+rob", "en-029+robert", "en-us-nyc+steph", "en-gb-scotland+grandpa",
                 "en-gb-x-gbclan+grandma", "en-gb-x-gbcwmd+linda"]
# MBROLA's English diphone voices (three American, one British; women and men) and the Debian package
# each needs besides ``mbrola``. Each is heard at two rates and at the pitches the others are, and with its
# copies it is one voice: held out whole by its fold (fold_split), as the benchmark's voices are unheard.
MBROLA_VOICES = {"mb-us1": "mbrola-us1", "mb-us2": "mbrola-us2", "mb-us3": "mbrola-us3", "mb-en1": "mbrola-en1"}
# In the order they were added: a voice's place gives its rates, pitches and fold (VOICES[i] is in voice
# fold i % FOLDS), so a voice added later goes last and the others keep theirs. The four MBROLA voices
# fall in four different folds.
VOICES = ESPEAK_VOICES[:28] + list(MBROLA_VOICES) + ESPEAK_VOICES[28:]
RATES = [125, 150, 190, 230]
PITCHES = (None, 30, 70)        # espeak-ng's -p, cycled over voice and rate: a voice is heard high and low
NEAR = ["lest", "let", "loft", "theft", "lag", "log", "bright", "fight", "ride", "rate", "white", "night", "might",
        "tight", "rice", "step", "stock", "spot", "shop", "stomp", "stops", "drop", "so", "low", "though", "toe",
        "show", "goal", "grow", "oh", "goat", "ago"]
# The dictionary's common words one phone edit from a command (speech_recogniser.near_pronunciations),
# less the benchmark's words and their homophones (light/lite, top, leg, no/know, lift).
NEIGHBOURS = ["cleft", "deft", "heft", "laughed", "leapt", "lent", "lefty",
              "bite", "sight", "height", "kite", "rat", "rout", "rise", "rhyme", "rights", "writer", "wrote",
              "root", "rot", "rut", "trite", "fright",
              "atop", "slop", "star", "steep", "stoop", "stopped", "stopper", "swap",
              "beau", "dough", "foe", "hoe", "joe", "mow", "row", "sew", "woe", "yo", "glow", "goes", "goo", "guy",
              "ego"]
# "go"'s vowel after a nasal, as it comes after every other kind of sound in NEAR and NEIGHBOURS
# ("mow" alone had one; added after the first fit of the cepstrum's edge frames heard the benchmark's
# "no" as "go"). Last in the list, so that the other cases keep their noise and seeds.
NASAL = ["note", "nose", "known", "moan", "nope"]
# The dictionary's words one more phone edit away (speech_recogniser.near_pronunciations' one-edit words
# not above, and common words two edits from a command): the "none" class of a fit on the hand-chosen
# near words alone had heard few sounds near a command but those, so a near word it had never heard
# (the benchmark's are all of that kind) was as likely to pass as not. Last in the lists, as NASAL.
FAR = ["ripe", "rife", "riot", "rye", "writ", "wrought", "goad", "goer", "leafed", "ow", "rile", "rhine", "ergo",
       "felt", "gift", "soft", "raft", "lost", "west", "best", "lend", "wide", "wine", "wife", "knife", "try",
       "pride", "fry", "ice", "lied", "stuff", "stack", "stall", "sock", "stamp", "strap", "steam", "cop", "pop",
       "mop", "hop", "chop", "stab", "start", "stay", "slip", "sleep", "gold", "ghost", "home", "phone", "snow",
       "blow", "slow", "bowl", "coal", "hole", "bone", "zone", "road", "boat", "coat", "code", "oak", "own",
       "grown"]
# Short everyday words that are no command (OTHER's sentences are mostly longer than a command and never
# decoded), and short phrases with a command inside other words, which must not give it.
SHORT = ["wait", "help", "yeah", "sorry", "again", "ready", "fine", "good", "cool", "sure", "done", "next", "back",
         "up", "down", "hi", "bye", "what", "why", "ouch", "wow", "alright", "eight", "ten", "apple", "table",
         "walk", "look", "here", "jump"]
PHRASES = ["go ahead", "go away", "right away", "stop there", "keep going", "go faster", "move right",
           "that's right", "I left my keys", "don't go", "stop playing", "go back", "all right then",
           "left and right", "we stopped"]
OTHER = ["turn left please", "I want to go home", "don't stop me now", "the right answer", "thank you",
         "good morning", "what time is it", "I am tired", "seven", "water", "okay", "maybe later", "coffee",
         "where are we", "four five six"]
NEAR_WORDS = NEAR + NEIGHBOURS + NASAL + FAR
# Every text, in the order that gives each its noise, gain and seed: new ones go at the end.
TEXTS = list(COMMANDS) + NEAR + OTHER + NEIGHBOURS + NASAL + FAR + SHORT + PHRASES
NOISE_RMS = (30.0, 80.0)
GAINS = (1.0, 0.5)
# The targets as rates (at most 1 false command in 48 near-word and in 96 other utterances),
# shared by the four words (fit_thresholds).
MAX_FALSE_NEAR_RATE = 1 / 48
MAX_FALSE_OTHER_RATE = 1 / 96
FOLDS = 5                       # voices held out four at a time
# The words that are no command, held out a fifth at a time with each voice fold (fold_split): the
# benchmark's near words and sentences are words the classifier never heard, so the held-out figures
# the thresholds are set on must be of words the fold's model never heard. With voices alone held out,
# every held-out near word had been trained on in other voices, and the figures rewarded a model for
# remembering words (the network's 178 of 240 commands there gave 3/48 and 4/96 false on the benchmark).
WORD_GROUPS = 5
# Speed perturbations of the training audio (resampling ratios): 8 % faster and higher, 8 % slower and
# lower. On the tuning set's held-out voices they doubled the "go"s recognised within the same budget.
PERTURBATIONS = ((12, 13), (13, 12))
# The classifiers the fit can train (--model), each with its L2 penalty (logistic: of 3, 10, 30, 100, 10
# gave the most commands on held-out voices; the network: 32 tanh units at 3, 64 at 10 did as well), and
# the fixed combinations of the two (COMBINATIONS). On voices AND words held out (compare), the mean of the
# two recognised 137 of the tuning set's 240 commands within the budget, the network 125, both-must-agree
# 131, the logistic model 103; so the mean was chosen, but on the benchmark (one run, the bundled model's
# in the same run) it did worse on the goal (left 10, right 12, stop 9, go 8 of 12, 0/48 and 0/96
# false, against 9/11/10/10 with 1/48 and 0/96), so the bundled model is still the logistic one, fitted on
# voices alone held out (its thresholds and TUNING figures are that fit's).
# The rule for the refit on the broader tuning set (43 espeak-ng and 4 MBROLA voices, 2026-12-18), written
# down before its benchmark run: the candidate is the model of --compare that recognises the most commands
# on voices and words held out, among the models whose 25 fold fits were run on that set. Only the
# logistic model's were: on twice the utterances, the network's fits (a 624 x 32 layer, 500 L-BFGS
# steps each) take hours on this machine's shared cores, and "mean" and "least" need them. So the
# candidate is the logistic model refitted on the broader set, with thresholds set on its held-out
# probabilities. It replaces the bundled weights and thresholds unless, on one benchmark run beside one
# of the bundled ones in the same session, it meets fewer of the goal's six terms (each command >= 11/12,
# <= 1/48, <= 1/96), or as many with a larger total shortfall (commands short of 11, plus false commands
# over 1).
# What came of it (one benchmark run each, the same session): the refit recognised left 7, right 6, stop
# 7, go 5 of 12 with 0/48 and 1/96 false commands (two of the six terms, shortfall 19), the bundled model
# 9, 11, 10, 10 with 1/48 and 0/96 (three terms, shortfall 4). So the bundled weights, thresholds and
# TUNING figures are still those of the twenty-voice fit, and what --write fits on this set is not what
# is bundled. On this set, voices and words held out, the refit recognised 160 of 488 commands within the
# budget, at thresholds of 0.990-0.998; the bundled model, on the voices it never heard, recognises 65 of
# the 23 new espeak-ng voices' 184 commands and 1 of the MBROLA voices' 64. The sound the logistic model
# reads does not carry from one voice to another: more kinds of voice in training made its classes overlap
# so that the false-command budget pushed every threshold up, instead of teaching it the words.
# The sound as Google's speech embedding describes it (10d335e, taken back by the commit after it): the
# network bundled as ONNX in openWakeWord 0.5.1's wheel, trained on real speech, over a 1.28 s window on
# the word, with the same decodes, folds and budget. The logistic model recognised 305-309 of the 488
# commands on voices and words held out without the speed copies, 327 with them (the network: 327
# without), and 345 when the window was also read 40 ms earlier and later (half the network's step),
# trained on all three and the three probabilities averaged. On the benchmark, one run of each beside
# the bundled model's in the same session: with the speed copies, left 10, right 7, stop 10, go 11 of 12,
# 1/48 and 3/96 false; with the moved windows too (the candidate written down before its run), 10, 8, 11,
# 8 with 1/48 and 6/96 (two of the six terms, shortfall 12, against the bundled model's three and 4). So
# the bundled model stays. All six false commands were the benchmark's "lift" heard as "left" (p
# 0.92-0.99; of the tuning set's words one vowel from "left", loft and laughed, none has its IH); every missed command
# was heard as its own class, below its threshold (0.51-0.93 against 0.91-0.95). The gain on held-out
# tuning voices (espeak-ng variants and MBROLA) did not carry to espeak-ng's four default voices.
MODEL_SETTINGS: dict[str, dict[str, float]] = {"logistic": {"penalty": 10.0}, "neural": {"hidden": 32, "penalty": 3.0}}
MODELS: dict[str, Callable[[np.ndarray, np.ndarray], Classifier]] = {
    "logistic": lambda x, labels: LogisticModel.fit(x, labels, **MODEL_SETTINGS["logistic"]),
    "neural": lambda x, labels: NeuralModel.fit(x, labels, hidden=int(MODEL_SETTINGS["neural"]["hidden"]),
                                                penalty=MODEL_SETTINGS["neural"]["penalty"]),
}
# Fixed combinations the choice may also make (compare), each a rule of speech_classifier.RULES over the
# two models: the mean of their probabilities, and the least of them (both must agree). Their held-out
# probabilities are the rule over the models' own (the same folds, fits that start from fixed seeds).
COMBINATIONS: dict[str, tuple[str, ...]] = {"mean": ("logistic", "neural"), "least": ("logistic", "neural")}
for _rule, _parts in COMBINATIONS.items():
    MODELS[_rule] = lambda x, labels, rule=_rule, parts=_parts: CombinedModel(
        tuple(MODELS[part](x, labels) for part in parts), rule)
PLUGINS = Path(__file__).resolve().parents[1] / "input_plugins" / "plugins"
THRESHOLDS_PY = PLUGINS / "speech_thresholds.py"
WEIGHTS_PY = PLUGINS / "speech_classifier_weights.py"


@dataclass(frozen=True)
class Case:
    text: str
    voice: str
    rate: int
    noise_rms: float
    gain: float
    seed: int
    pitch: int | None = None    # espeak-ng's -p (0-99); None: the voice's own

    @property
    def kind(self) -> str:
        return "command" if self.text in COMMANDS else "near" if self.text in NEAR_WORDS else "other"


def cases() -> list[Case]:
    """Every utterance of the tuning set; noise, gain and seed vary with the case, never one seed for all."""
    found = []
    for v, voice in enumerate(VOICES):
        # Two rates for each of the first ten voices (slow and fast: every rate in five voices), the first of
        # those for the others that vary them (other sexes, pitches and accents than theirs); two for each
        # MBROLA voice, the other kind of synthesis, which has four voices only.
        for rate in RATES[1 - v % 2::2][: 2 if v < 10 or voice in MBROLA_VOICES else 1]:
            r = RATES.index(rate)
            for i, text in enumerate(TEXTS):
                found.append(Case(text, voice, rate, NOISE_RMS[(i + rate) % 2], GAINS[(i // 2 + rate) % 2],
                                  seed=1000 + 7 * i + rate, pitch=PITCHES[(v + r) % len(PITCHES)]))
            for i, text in enumerate(COMMANDS):     # each command a second time, at another pitch and noise
                found.append(Case(text, voice, rate, NOISE_RMS[(i + rate + 1) % 2], GAINS[(i // 2 + rate + 1) % 2],
                                  seed=5000 + 7 * i + rate, pitch=PITCHES[(v + r + 1) % len(PITCHES)]))
    return found


class MissingVoice(RuntimeError):
    """espeak-ng cannot speak a tuning voice; the message names the Debian packages to install."""


def require_voice(voice: str) -> None:
    """Raise :class:`MissingVoice`, naming the Debian packages to install, when espeak-ng cannot speak ``voice``
    (an MBROLA voice needs the ``mbrola`` program and the voice's own package, :data:`MBROLA_VOICES`).

    >>> require_voice("en-us+m7") if shutil.which("espeak-ng") else None
    """
    if shutil.which("espeak-ng") is None:
        raise MissingVoice(f"speech tuning: espeak-ng is not installed, so voice {voice} cannot be decoded: "
                           "apt-get install espeak-ng")
    if voice not in MBROLA_VOICES:
        return
    missing = [] if shutil.which("mbrola") else ["mbrola"]
    with tempfile.TemporaryDirectory() as folder:
        spoken = subprocess.run(["espeak-ng", "-v", voice, "-w", str(Path(folder) / "go.wav"), "go"],
                                capture_output=True, check=False)
    if spoken.returncode != 0:
        missing.append(MBROLA_VOICES[voice])
    if missing:
        packages = " ".join(dict.fromkeys(missing))
        raise MissingVoice(f"speech tuning: espeak-ng cannot speak the MBROLA voice {voice}: install the Debian "
                           f"package(s) {packages} (apt-get install {packages}; they are in Debian's contrib and "
                           "non-free sections), or run with a --cache that already holds that voice's decodes")


def collect(all_cases: list[Case], progress: bool = True, cache: Path | None = None) -> list[dict]:
    """Decode every case; one record per decoded utterance with what the classifier reads (``features``;
    None for a case that gave no utterance short enough to decode), the utterance's audio and the
    decodes' outcome (``best``, ``llr_phone``, ``llr_near``), so that other features can be tried on the
    same decodes. ``cache``: a folder keeping each voice's decodes (pocketsphinx is the slow part), read
    back for the cases already there."""
    from input_plugins.plugins.speech_recogniser import CommandRecogniser
    recogniser = CommandRecogniser()
    recogniser.model = None     # the decodes alone: the bundled model (perhaps of other features) is not asked
    stored: dict[str, dict[Case, list[dict]]] = {}
    checked: set[str] = set()       # voices espeak-ng was found to speak (require_voice)
    records = []
    iterator = all_cases
    if progress:
        from tqdm import tqdm
        iterator = tqdm(all_cases, desc="speech tuning set", file=sys.stderr)
    for case in iterator:
        if cache is not None and case.voice not in stored:
            stored[case.voice] = _read_cache(cache, case.voice)
        found = stored.get(case.voice, {}).get(case)
        if found is None:
            if case.voice not in checked:
                require_voice(case.voice)
                checked.add(case.voice)
            found = _decode_case(case, recogniser)
            if cache is not None:
                stored[case.voice][case] = found
                if len(stored[case.voice]) % 25 == 0:
                    _write_cache(cache, case.voice, stored[case.voice])
        records += [{**r, "case": case} for r in found]
    if cache is not None:
        for voice, decoded in stored.items():
            _write_cache(cache, voice, decoded)
    recogniser.close()
    for record in records:
        record["features"] = None if record["audio"] is None else verdict_features(
            record["audio"], record["best"], record["llr_phone"], record["llr_near"])
    return records


class _KeepingAudio:
    """A recogniser that keeps the audio of each verdict it gives (the spotter decides which count)."""

    def __init__(self, recogniser: Any) -> None:
        self.recogniser = recogniser
        self.heard: list[tuple[Any, np.ndarray]] = []

    def recognise(self, audio: np.ndarray) -> Any:
        verdict = self.recogniser.recognise(audio)
        self.heard.append((verdict, np.array(audio, dtype=np.int16)))
        return verdict


def _decode_case(case: Case, recogniser: Any) -> list[dict]:
    from bench.speech import in_room, say
    word = say(case.text, case.voice, case.rate, case.pitch)
    audio, _ = in_room(word * case.gain, case.noise_rms, case.seed)
    keeping = _KeepingAudio(recogniser)
    spotter = CommandSpotter(recogniser=keeping)      # type: ignore[arg-type]
    spotter.process(audio)
    spotter.flush()
    found = []
    for verdict in spotter.verdicts:
        heard = next(a for v, a in keeping.heard if v is verdict)
        found.append({"audio": heard, "best": verdict.best, "llr_phone": verdict.llr_phone,
                      "llr_near": verdict.llr_near})
    return found or [{"audio": None, "best": None, "llr_phone": -np.inf, "llr_near": -np.inf}]


def _cache_path(cache: Path, voice: str) -> Path:
    return Path(cache) / f"{voice.replace('+', '_')}.pickle"


def _read_cache(cache: Path, voice: str) -> dict[Case, list[dict]]:
    path = _cache_path(cache, voice)
    if not path.exists():
        return {}
    with path.open("rb") as handle:
        loaded: dict[tuple, list[dict]] = pickle.load(handle)
    return {key if isinstance(key, Case) else Case(*key): found for key, found in loaded.items()}


def _write_cache(cache: Path, voice: str, decoded: dict[Case, list[dict]]) -> None:
    path = _cache_path(cache, voice)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(".partial")
    with partial.open("wb") as handle:      # cases as tuples: the file reads back whoever wrote it
        pickle.dump({astuple(case): found for case, found in decoded.items()}, handle)
    partial.replace(path)


def _label(case: Case) -> int:
    return CLASSES.index(case.text) if case.text in COMMANDS else NONE


def _table(records: list[dict]) -> tuple[list[dict], np.ndarray, np.ndarray, np.ndarray]:
    """The records that have features, their features, their classes and their voices."""
    kept = [r for r in records if r["features"] is not None]
    x = np.array([r["features"] for r in kept])
    return kept, x, np.array([_label(r["case"]) for r in kept]), np.array([r["case"].voice for r in kept])


def perturbed_features(kept: list[dict]) -> list[np.ndarray]:
    """For each of :data:`PERTURBATIONS`, the features of every record's audio played that much faster or
    slower (higher or lower voice, shorter or longer vowels), with the same decodes: more speakers for the
    sound's part of the model than espeak-ng has voices. Records without audio get their own features."""
    from scipy.signal import resample_poly
    tables = []
    for up, down in PERTURBATIONS:
        rows = []
        for record in kept:
            if record.get("audio") is None:
                rows.append(record["features"])
                continue
            audio = np.clip(resample_poly(np.asarray(record["audio"], dtype=np.float64), up, down), -32768, 32767)
            rows.append(verdict_features(audio, record["best"], record["llr_phone"], record["llr_near"]))
        tables.append(np.array(rows))
    return tables


def _fit(x: np.ndarray, perturbed: list[np.ndarray], labels: np.ndarray, kind: str) -> Classifier:
    return MODELS[kind](np.concatenate([x, *perturbed]), np.concatenate([labels] * (1 + len(perturbed))))


def _pronunciations() -> dict[str, set[tuple[str, ...]]]:
    """The bundled dictionary's pronunciations of each word (lower case, without the "(2)" of a variant)."""
    from pocketsphinx import get_model_path
    found: dict[str, set[tuple[str, ...]]] = {}
    with open(get_model_path("en-us/cmudict-en-us.dict"), encoding="utf-8") as handle:
        for line in handle:
            parts = line.split("#")[0].split()
            if len(parts) > 1:
                found.setdefault(parts[0].split("(")[0].lower(), set()).add(tuple(parts[1:]))
    return found


def word_groups(texts: list[str] | np.ndarray) -> dict[str, int]:
    """Each text that is no command, in one of :data:`WORD_GROUPS` groups for the cross-validation.

    Texts that share a word that is no command ("good", "good morning") or a word's pronunciation
    (homophones: "so" and "sew", "toe" and "tow") are in the same group, so that a held-out text is not
    heard in training under another spelling or inside another sentence. The linked texts are dealt
    out largest first, each to the group holding the fewest texts so far.

    >>> groups = word_groups(["so", "sew", "good", "good morning", "left", "rat"])
    >>> groups["so"] == groups["sew"], groups["good"] == groups["good morning"], "left" in groups
    (True, True, False)
    """
    spoken = _pronunciations()
    unique = list(dict.fromkeys(str(t) for t in texts if t not in COMMANDS))
    parent = list(range(len(unique)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    owner: dict[object, int] = {}
    for i, text in enumerate(unique):
        for word in text.lower().replace(",", " ").split():
            if word in COMMANDS:
                continue            # every fold trains on the commands
            for key in [("word", word)] + [("phones", p) for p in spoken.get(word, ())]:
                if key in owner:
                    parent[root(i)] = root(owner[key])
                else:
                    owner[key] = i
    linked: dict[int, list[str]] = {}
    for i, text in enumerate(unique):
        linked.setdefault(root(i), []).append(text)
    sizes = [0] * WORD_GROUPS
    groups: dict[str, int] = {}
    for members in sorted(linked.values(), key=len, reverse=True):     # stable: the lists' order breaks ties
        g = sizes.index(min(sizes))
        sizes[g] += len(members)
        groups.update((text, g) for text in members)
    return groups


def fold_split(texts: list[str] | np.ndarray, voices: list[str] | np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """The cross-validation's folds, as (trained, held) masks over utterances given by their texts and voices:
    one fold for each pair of a voice fold (:data:`FOLDS`, ``VOICES[i]`` in fold ``i % FOLDS``) and a word
    group (:func:`word_groups`). Held: the voice fold's utterances of that group's words, and a share of
    its commands (every command record of the voice fold in exactly one word group's fold); trained: the
    other voices' commands and their words outside that group. So a held-out near word is a word no
    training utterance of its fold contained, said by a voice the fold never heard, as the benchmark's are.

    >>> texts, voices = ["go", "mow", "seven"] * 5, [v for v in VOICES[:5] for _ in range(3)]
    >>> splits = fold_split(texts, voices)
    >>> len(splits) == FOLDS * WORD_GROUPS, int(sum(held.sum() for _, held in splits)) == len(texts)
    (True, True)
    """
    unknown = sorted(set(map(str, voices)) - set(VOICES))
    if unknown:
        raise ValueError(f"speech tuning: voices {unknown} are not in bench/speech_tuning.py's VOICES")
    texts, voices = np.asarray(texts), np.asarray(voices)
    groups = word_groups(texts)
    voice_fold = np.array([VOICES.index(str(v)) % FOLDS for v in voices])
    command = np.isin(texts, list(COMMANDS))
    group = np.array([groups.get(str(t), -1) for t in texts])
    for fold in range(FOLDS):
        mine = np.flatnonzero(command & (voice_fold == fold))
        group[mine] = np.arange(len(mine)) % WORD_GROUPS
    return [((voice_fold != fold) & (command | (group != g)), (voice_fold == fold) & (group == g))
            for fold in range(FOLDS) for g in range(WORD_GROUPS)]


def held_out_probabilities(records: list[dict], kind: str = "logistic",
                           progress: bool = False) -> tuple[list[dict], np.ndarray]:
    """Each utterance's class probabilities from a model trained without its voice (and those of its voice
    fold) and, for a word that is no command, without its word (and those of its word group: :func:`fold_split`),
    on the remaining utterances and their perturbed copies; the held-out ones are scored as heard."""
    kept, x, labels, voices = _table(records)
    texts = np.array([r["case"].text for r in kept])
    perturbed = perturbed_features(kept)
    probabilities = np.full((len(kept), len(CLASSES)), np.nan)
    splits = fold_split(texts, voices)
    if progress:
        from tqdm import tqdm
        splits = tqdm(splits, desc=f"speech tuning folds ({kind})", file=sys.stderr)
    for trained, held in splits:
        if held.any():
            model = _fit(x[trained], [p[trained] for p in perturbed], labels[trained], kind)
            probabilities[held] = model.probabilities(x[held])
    return kept, probabilities


def _accepted(probabilities: np.ndarray, thresholds: dict[str, Threshold]) -> list[str | None]:
    words: list[str | None] = []
    for p in probabilities:
        top = int(np.argmax(p))
        word = CLASSES[top]
        words.append(word if word is not None and p[top] >= thresholds[word].probability else None)
    return words


def evaluate(records: list[dict], probabilities: np.ndarray, thresholds: dict[str, Threshold]) -> dict:
    """The figures the benchmark reports, on the tuning set (``probabilities`` for the records with features)."""
    by_case: dict[Case, list[str]] = {r["case"]: [] for r in records}
    kept = [r for r in records if r["features"] is not None]
    for record, word in zip(kept, _accepted(probabilities, thresholds), strict=True):
        if word is not None:
            by_case[record["case"]].append(word)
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


def fit_thresholds(records: list[dict], probabilities: np.ndarray) -> dict[str, Threshold]:
    """Per command, a probability threshold, on held-out probabilities (``probabilities`` for the records
    with features). The issue's budget of false commands is shared by the four words, not split evenly:
    the thresholds are lowered one recognised utterance at a time, always for the word recognised least
    so far (as a share of its utterances), while the words' false commands together stay within the
    budget; a word whose next step would break it stays where it is. The issue asks every word to be
    recognised, so the word that lags gets the budget first (split evenly, "go", whose neighbours are
    many, kept a threshold so high that it was rarely heard while "left" had budget to spare)."""
    kept = [r for r in records if r["features"] is not None]
    counts = {kind: len({r["case"] for r in records if r["case"].kind == kind}) for kind in ("near", "other")}
    budget = {"near": int(MAX_FALSE_NEAR_RATE * counts["near"]), "other": int(MAX_FALSE_OTHER_RATE * counts["other"])}
    # Another command heard as this one counts against the near-word budget: it is as wrong.
    kinds = np.array(["near" if r["case"].kind == "command" else r["case"].kind for r in kept])
    texts = np.array([r["case"].text for r in kept])
    top = probabilities.argmax(axis=1)
    words = [w for w in CLASSES[:NONE] if w is not None]
    mine = {w: top == k for k, w in enumerate(words)}
    p = {w: probabilities[:, k] for k, w in enumerate(words)}
    steps = {w: np.sort(np.unique(p[w][mine[w] & (texts == w)]))[::-1] for w in words}
    said = {w: max(1, int((texts == w).sum())) for w in words}
    taken = {w: 0 for w in words}           # how many of its steps each word has gone down

    def threshold(word: str, step: int) -> float:
        return float(steps[word][step - 1]) if step else 1.0

    def false(word: str, step: int) -> dict[str, int]:
        passed = mine[word] & (p[word] >= threshold(word, step)) & (texts != word)
        return {kind: int((passed & (kinds == kind)).sum()) for kind in budget}

    def hits(word: str) -> int:
        return int((mine[word] & (p[word] >= threshold(word, taken[word])) & (texts == word)).sum())

    spent = {w: false(w, 0) for w in words}
    stuck: set[str] = set()
    while True:
        open_words = [w for w in words if w not in stuck and taken[w] < len(steps[w])]
        if not open_words:
            break
        word = min(open_words, key=lambda w: hits(w) / said[w])
        trial = false(word, taken[word] + 1)
        if any(sum(spent[w][kind] for w in words if w != word) + trial[kind] > budget[kind] for kind in budget):
            stuck.add(word)
            continue
        taken[word] += 1
        spent[word] = trial
    fitted = {}
    for word in words:
        chosen = threshold(word, taken[word])
        below = p[word][mine[word] & (p[word] < chosen)]
        if not len(below):
            fitted[word] = Threshold(round(chosen, 4) if round(chosen, 4) <= chosen else chosen)
            continue
        # Four decimals, rounded up so that the rounding cannot let in the rejected utterance below (it
        # did: a near word with a probability a hair under the middle of a narrow gap passed), and never
        # above the lowest one accepted.
        middle = math.ceil((chosen + float(below.max())) / 2 * 1e4) / 1e4
        fitted[word] = Threshold(middle if middle <= chosen else chosen)
    return fitted


def _held_out_cached(records: list[dict], kind: str, cache: Path | None,
                     progress: bool = False) -> np.ndarray:
    """:func:`held_out_probabilities`, kept in ``cache`` (the folds' fits are the slow part after the decodes)
    under a name that changes with the utterances, their features, the folds and the model's settings."""
    if kind in COMBINATIONS:
        return np.asarray(RULES[kind](np.array([_held_out_cached(records, part, cache, progress)
                                                for part in COMBINATIONS[kind]])))
    kept, x, _, _ = _table(records)
    path = None
    if cache is not None:
        import hashlib
        digest = hashlib.sha1(repr(([astuple(r["case"]) for r in kept], FOLDS, WORD_GROUPS, PERTURBATIONS,
                                    MODEL_SETTINGS[kind])).encode() + x.tobytes()).hexdigest()[:16]
        path = Path(cache) / f"held_out_{kind}_{digest}.npy"
        if path.exists():
            return np.asarray(np.load(path))
    _, probabilities = held_out_probabilities(records, kind, progress)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path, probabilities)
    return probabilities


def _recognised(figures: dict) -> int:
    return sum(int(str(v).split("/")[0]) for v in figures["recognised"].values())


def compare(records: list[dict], cache: Path | None = None, progress: bool = False,
            kinds: list[str] | None = None) -> dict:
    """Each classifier's (and combination's) figures on the held-out voices and words, its thresholds set
    there as the fit sets them, and the one that recognises the most commands within the false-command
    budget (which every fit keeps to): the choice of model, made on the tuning set alone. ``kinds``: the
    models to compare (default: every one of :data:`MODELS`)."""
    found = {}
    for kind in kinds or list(MODELS):
        probabilities = _held_out_cached(records, kind, cache, progress)
        thresholds = fit_thresholds(records, probabilities)
        figures = evaluate(records, probabilities, thresholds)
        found[kind] = {"commands_recognised": _recognised(figures), **figures,
                       "thresholds": {w: t.probability for w, t in thresholds.items()}}
    return {"held_out_voices_and_words": found,
            "chosen": max(found, key=lambda k: found[k]["commands_recognised"])}


def fit(records: list[dict], kind: str = "logistic",
        cache: Path | None = None) -> tuple[Classifier, dict[str, Threshold], dict]:
    """The model on every tuning utterance, the thresholds and figures from the held-out voices and words."""
    probabilities = _held_out_cached(records, kind, cache, progress=cache is not None)
    thresholds = fit_thresholds(records, probabilities)
    figures = evaluate(records, probabilities, thresholds)
    kept, x, labels, _ = _table(records)
    return _fit(x, perturbed_features(kept), labels, kind), thresholds, figures


def write(model: Classifier, thresholds: dict[str, Threshold], figures: dict) -> None:
    header = ("The speech classifier's weights, written by ``python -m bench.speech_tuning --write`` from the\n"
              "tuning set only (see bench/speech_tuning.py); do not edit by hand.\n")
    WEIGHTS_PY.write_text(model.to_source(header), encoding="utf-8")
    text = THRESHOLDS_PY.read_text(encoding="utf-8")
    head = text[: text.index("THRESHOLDS: dict")]
    body = "THRESHOLDS: dict[str, Threshold] = {\n"
    body += "".join(f'    "{w}": Threshold(probability={t.probability!r}),\n' for w, t in thresholds.items())
    body += "}\n\n# The tuning set's figures with these thresholds, on voices and words held out of the model's\n"
    body += "# training (python -m bench.speech_tuning --write).\n"
    body += f"TUNING: dict = {json.dumps(figures, indent=4)}\n"
    THRESHOLDS_PY.write_text(head + body, encoding="utf-8")


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.speech_tuning", description=__doc__.split("\n")[0])
    parser.add_argument("--write", action="store_true",
                        help="refit, write speech_classifier_weights.py and speech_thresholds.py")
    parser.add_argument("--cache", type=Path, default=None,
                        help="a folder keeping the decodes, read back on the next run (pocketsphinx is the slow part)")
    parser.add_argument("--model", choices=sorted(MODELS), default="logistic",
                        help="the classifier to fit (the bundled one is logistic; --compare ranks them)")
    parser.add_argument("--compare", action="store_true",
                        help="every model's held-out figures, and the one that recognises the most commands")
    parser.add_argument("--compare-models", default="",
                        help="with --compare, only these models (comma-separated, of: " + ", ".join(MODELS) + ")")
    parser.add_argument("--voices", default="",
                        help="only decode these voices (comma-separated) into --cache, and fit nothing")
    args = parser.parse_args(argv)
    kinds = [k for k in args.compare_models.split(",") if k]
    if set(kinds) - set(MODELS):
        parser.error(f"--compare-models: {sorted(set(kinds) - set(MODELS))} are not of {sorted(MODELS)}")
    try:
        return _run(args, kinds)
    except MissingVoice as error:
        print(error, file=sys.stderr)
        return 2


def _run(args: argparse.Namespace, kinds: list[str]) -> int:
    if args.voices:
        chosen = set(args.voices.split(","))
        # Every voice at one rate before any at the next: a run cut short still holds every voice.
        order = {rate: k for k, rate in enumerate(RATES[1::2] + RATES[0::2])}
        collect(sorted((c for c in cases() if c.voice in chosen), key=lambda c: order[c.rate]), cache=args.cache)
        return 0
    records = collect(cases(), cache=args.cache)
    if args.compare:
        print(json.dumps(compare(records, args.cache, progress=True, kinds=kinds), indent=2))
        return 0
    if args.write:
        model, thresholds, figures = fit(records, args.model, args.cache)
        write(model, thresholds, figures)
        result = {"thresholds": {w: t._asdict() for w, t in thresholds.items()},
                  "tuning_set_held_out_voices_and_words": figures}
    else:
        from input_plugins.plugins.speech_classifier import load_model
        model = load_model()
        if model is None:
            print("bench.speech_tuning: no classifier yet; run with --write", file=sys.stderr)
            return 2
        kept, x, _, _ = _table(records)
        result = {"thresholds": {w: t._asdict() for w, t in THRESHOLDS.items()},
                  "tuning_set_bundled_model (in-sample on the voices it was fitted on)": evaluate(
                      records, model.probabilities(x), THRESHOLDS),
                  "tuning_set_held_out (stored by the fit; speech_thresholds.py says what was held out)": TUNING}
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
