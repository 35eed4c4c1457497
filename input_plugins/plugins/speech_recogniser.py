"""Is an utterance one of the commands? Three decodes of the same audio, then a classifier over them and the sound.

One pocketsphinx decoder (the bundled en-us model, offline) decodes the utterance three times:

- the **command grammar**: exactly one of left, right, stop, go, with silence around it;
- the **near words**: every pronunciation of the dictionary one phone edit away from a command
  ("lift", "let", "rate", "no", "so", ...), built from the dictionary, not from any test list;
- a **free phone loop** (every phone after any phone, equally likely): the garbage model, the best
  the audio can be explained by speech that is no word in particular.

The grammar's best command gets two log-likelihood ratios per frame, against each of the other two.
All senones are scored in every frame (``compallsen``) so that the three decodes' path scores are
normalised alike and their difference is a true ratio. On its own the ratio is not enough: the en-us
model hears espeak-ng's "left" as "lift" and its "go" as "no", so a threshold that keeps "lift" and
"no" out keeps "left" and "go" out too. The second stage (``speech_classifier``) weighs the ratios with
the utterance's own sound and gives each command a probability; a command is accepted when it is the
most probable class (of the four and "none") and its probability reaches that word's threshold. The
model and the thresholds are fitted by ``python -m bench.speech_tuning --write`` on voices, rates and
words the benchmark does not use.

>>> recogniser = CommandRecogniser()
>>> recogniser.recognise(np.zeros(8000, dtype=np.int16)).word is None
True
>>> recogniser.close()
"""
from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from input_plugins.plugins.speech_classifier import CLASSES, NONE, Classifier, load_model, verdict_features
from input_plugins.plugins.speech_segmenter import FRAME_SAMPLES, SPEECH_RMS_MIN
from input_plugins.plugins.speech_thresholds import THRESHOLDS, Threshold

COMMANDS = {"left": "L EH F T", "right": "R AY T", "stop": "S T AA P", "go": "G OW"}
PHONES = ("AA AE AH AO AW AY B CH D DH EH ER EY F G HH IH IY JH K L M N NG OW OY P R S SH T TH UH UW V W "
          "Y Z ZH").split()
FRAMES_PER_S = 100
LOG_BASE = 1.0001               # pocketsphinx's log base: scores are log_{1.0001} likelihoods


def _log(value: float) -> float:
    """pocketsphinx's Python scores are exp'ed; back to its log domain (-inf for an underflow)."""
    return math.log(value) / math.log(LOG_BASE) if value > 0 else -math.inf


def _one_edit_apart(a: tuple[str, ...], b: tuple[str, ...]) -> bool:
    """True when ``b`` is ``a`` with one phone substituted, inserted or deleted."""
    if len(a) == len(b):
        return sum(x != y for x, y in zip(a, b, strict=True)) == 1
    if abs(len(a) - len(b)) != 1:
        return False
    short, long = (a, b) if len(a) < len(b) else (b, a)
    i = next((k for k, (x, y) in enumerate(zip(short, long, strict=False)) if x != y), len(short))
    return short[i:] == long[i + 1:]


@lru_cache(maxsize=1)
def near_pronunciations() -> tuple[tuple[str, ...], ...]:
    """Every pronunciation in the bundled dictionary one phone edit from a command's (and not a
    command's own: "write" sounds like "right" and counts as it).

    >>> ("L IH F T".split() in map(list, near_pronunciations()), ("N OW".split() in map(list, near_pronunciations())))
    (True, True)
    """
    from pocketsphinx import get_model_path
    commands = [tuple(p.split()) for p in COMMANDS.values()]
    found: set[tuple[str, ...]] = set()
    with open(get_model_path("en-us/cmudict-en-us.dict"), encoding="utf-8") as handle:
        for line in handle:
            phones = tuple(line.split("#")[0].split()[1:])
            if not phones or phones in commands:
                continue
            if any(_one_edit_apart(phones, c) for c in commands):
                found.add(phones)
    return tuple(sorted(found))


@dataclass(frozen=True)
class Verdict:
    """What the recogniser made of one utterance."""
    word: str | None            # the accepted command, or None
    best: str | None            # the grammar's best command, accepted or not
    llr_phone: float            # per frame, command grammar against the free phone loop
    llr_near: float             # per frame, command grammar against the best near word
    near: str                   # that near word's phones
    frames: int
    classified: str | None = None   # the classifier's most probable class (None: "none", or no model)
    probability: float = math.nan   # its probability
    features: np.ndarray | None = field(default=None, repr=False, compare=False)   # what the classifier read


class CommandRecogniser:
    """``recognise(audio)`` for one utterance of 16 kHz int16 audio, silence around it included."""

    def __init__(self, thresholds: dict[str, Threshold] | None = None,
                 model: Classifier | None = None) -> None:
        """``model``: the classifier (default: the bundled one; without one no command is accepted)."""
        from pocketsphinx import Decoder
        self.thresholds = {**THRESHOLDS, **(thresholds or {})}
        self.model = model if model is not None else load_model()
        unknown = sorted(set(self.thresholds) - set(COMMANDS))
        if unknown:
            raise ValueError(f"speech: thresholds for unknown words {unknown}; the words are {list(COMMANDS)}")
        self._folder = tempfile.TemporaryDirectory(prefix="magupta-speech-")
        folder = Path(self._folder.name)
        near = near_pronunciations()
        self._near_phones = {f"near{i}": " ".join(p) for i, p in enumerate(near)}
        lexicon = [f"{w} {p}" for w, p in COMMANDS.items()] + [f"{w} {p}" for w, p in self._near_phones.items()]
        (folder / "words.dict").write_text("\n".join(lexicon) + "\n", encoding="utf-8")
        (folder / "phones.arpa").write_text(_uniform_phone_lm(), encoding="utf-8")
        self.decoder = Decoder(lm=None, dict=str(folder / "words.dict"), loglevel="FATAL",
                               compallsen=True, bestpath=False)
        for name, words in (("commands", list(COMMANDS)), ("near", list(self._near_phones))):
            # Every word equally likely: the grammar's own prior must not tilt the ratio.
            self.decoder.add_fsg(name, self.decoder.create_fsg(name, 0, 1, [(0, 1, 1.0, w) for w in words]))
        self.decoder.add_allphone_file("phones", str(folder / "phones.arpa"))

    def _decode(self, search: str, audio: np.ndarray) -> tuple[str, float]:
        # The noise estimate of the front end would otherwise carry over from the last decode: every
        # decode starts afresh, so a verdict depends on this utterance alone, not on what came before.
        self.decoder.reinit_feat()
        self.decoder.activate_search(search)
        self.decoder.start_utt()
        self.decoder.process_raw(audio.tobytes(), False, True)     # the whole utterance: batch CMN
        self.decoder.end_utt()
        hypothesis = self.decoder.hyp()
        if hypothesis is None:
            return "", -math.inf
        return hypothesis.hypstr.strip(), _log(hypothesis.score)

    def recognise(self, audio: np.ndarray) -> Verdict:
        audio = np.ascontiguousarray(audio, dtype=np.int16)
        frames = max(1, len(audio) * FRAMES_PER_S // 16000)
        hypothesis, command = self._decode("commands", audio)
        best: str | None = hypothesis
        near, near_score = self._decode("near", audio)
        _, phone_score = self._decode("phones", audio)
        near_phones = self._near_phones.get(near, near)
        if best not in COMMANDS or not math.isfinite(command):
            best, llr_phone, llr_near = None, -math.inf, -math.inf
        else:
            llr_phone = (command - phone_score) / frames
            llr_near = (command - near_score) / frames if math.isfinite(near_score) else math.inf
        features = verdict_features(audio, best, llr_phone, llr_near)
        if self.model is None or best is None or not _loud_enough(audio):
            # Without a model, when the grammar itself found no command, or when nothing in the audio is
            # loud enough to be speech (the segmenter's own floor), nothing is accepted.
            return Verdict(None, best, llr_phone, llr_near, near_phones, frames, features=features)
        probabilities = self.model.probabilities(features)[0]
        top = int(np.argmax(probabilities))
        classified = CLASSES[top]
        accepted = classified is not None and top != NONE \
            and probabilities[top] >= self.thresholds[classified].probability
        return Verdict(classified if accepted else None, best, llr_phone, llr_near, near_phones, frames,
                       classified, float(probabilities[top]), features)

    def close(self) -> None:
        self._folder.cleanup()


def _loud_enough(audio: np.ndarray) -> bool:
    """Whether some 10 ms of the audio is as loud as the segmenter asks of speech."""
    usable = len(audio) - len(audio) % FRAME_SAMPLES
    if not usable:
        return False
    frames = audio[:usable].astype(np.float64).reshape(-1, FRAME_SAMPLES)
    return bool(np.sqrt((frames ** 2).mean(axis=1)).max() > SPEECH_RMS_MIN)


def _uniform_phone_lm() -> str:
    """An ARPA unigram model in which every phone (and silence) is equally likely."""
    units = PHONES + ["SIL"]
    log_p = math.log10(1.0 / len(units))
    lines = ["\\data\\", f"ngram 1={len(units) + 2}", "", "\\1-grams:"]
    lines += [f"{log_p:.4f} {unit}" for unit in units] + [f"{log_p:.4f} <s>", f"{log_p:.4f} </s>", "", "\\end\\"]
    return "\n".join(lines) + "\n"
