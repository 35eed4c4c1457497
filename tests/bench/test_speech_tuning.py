"""The speech tuning set and its fit: what it holds out from the benchmark, and thresholds that keep to the budget."""
import shutil
from pathlib import Path

import numpy as np
import pytest

from bench import speech, speech_tuning
from bench.speech_tuning import Case, evaluate, fit_thresholds
from input_plugins.plugins.speech_classifier import CLASSES


def test_the_tuning_set_shares_no_voice_rate_or_word_with_the_benchmark():
    tuning = speech_tuning.cases()
    assert not {c.voice for c in tuning} & set(speech.VOICES)
    assert not {c.rate for c in tuning} & set(speech.SPEEDS)
    words = {c.text for c in tuning} - set(speech.COMMANDS)
    assert not words & set(speech.NEAR + speech.OTHER)
    assert not words & {"lite", "know", "lift", "leg", "top"}          # nor the benchmark's words' homophones
    assert len({(c.noise_rms, c.gain) for c in tuning}) > 1 and len({c.seed for c in tuning}) > 100
    for voice in {c.voice for c in tuning}:       # nor a benchmark voice's variant, in any dialect
        dialect, *variant = voice.split("+")
        assert not set(variant) & {"m3", "f3"}, voice
        assert voice not in {"en-gb", "en-uk"}, voice                  # "en" under another name


def test_the_tuning_set_holds_both_kinds_of_voice_each_mbrola_voice_held_out_whole():
    """MBROLA's diphone voices beside espeak-ng's formant ones, each at two rates and several pitches, and
    each in a voice fold of its own: its copies are one voice, never split between training and held-out."""
    tuning = speech_tuning.cases()
    mbrola = set(speech_tuning.MBROLA_VOICES)
    assert mbrola <= {c.voice for c in tuning} and len(speech_tuning.ESPEAK_VOICES) >= 40
    assert not mbrola & set(speech_tuning.ESPEAK_VOICES) and len(set(speech_tuning.VOICES)) == len(speech_tuning.VOICES)
    for voice in mbrola:
        said = [c for c in tuning if c.voice == voice]
        assert len({c.rate for c in said}) == 2 and len({c.pitch for c in said}) > 1
    assert len({speech_tuning.VOICES.index(v) % speech_tuning.FOLDS for v in mbrola}) == len(mbrola)
    texts, voices = np.array([c.text for c in tuning]), np.array([c.voice for c in tuning])
    for trained, held in speech_tuning.fold_split(texts, voices):
        for voice in mbrola & set(voices[held]):
            assert not (trained & (voices == voice)).any()


@pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng is not installed (make test installs it)")
def test_a_missing_mbrola_voice_names_the_package_to_install(monkeypatch, capsys):
    monkeypatch.setattr(speech_tuning, "MBROLA_VOICES", {"mb-xx9": "mbrola-xx9"})
    with pytest.raises(speech_tuning.MissingVoice, match="mbrola-xx9"):
        speech_tuning.require_voice("mb-xx9")
    speech_tuning.require_voice(speech_tuning.ESPEAK_VOICES[0])          # an espeak-ng voice needs no package
    chosen = [Case("go", "mb-xx9", 150, 30.0, 1.0, 1)]
    with pytest.raises(speech_tuning.MissingVoice, match="apt-get install .*mbrola-xx9"):
        speech_tuning.collect(chosen, progress=False)


def _records(n_per_kind=200, seed=0):
    """Synthetic records: every command and near/other words, with random class probabilities where the
    commands are likelier to be themselves."""
    rng = np.random.default_rng(seed)
    records, rows = [], []
    texts = [("go", "command"), ("mow", "near"), ("seven", "other")]
    for text, _ in texts:
        for i in range(n_per_kind):
            case = Case(text, speech_tuning.VOICES[i % 10], 125, 30.0, 1.0, i)
            records.append({"case": case, "features": np.zeros(3)})
            p = rng.dirichlet(np.ones(len(CLASSES)))
            if text == "go":
                p = 0.3 * p + 0.7 * np.eye(len(CLASSES))[3] * rng.uniform(0.5, 1.0)
                p /= p.sum()
            elif text == "mow" and i % 4 == 0:        # a quarter of the near words look like "go"
                p = 0.4 * p + 0.6 * np.eye(len(CLASSES))[3]
            rows.append(p)
    return records, np.array(rows)


def test_fitted_thresholds_keep_the_words_false_commands_together_within_the_budget():
    records, probabilities = _records()
    thresholds = fit_thresholds(records, probabilities)
    near_budget = int(speech_tuning.MAX_FALSE_NEAR_RATE * 200)
    mine = probabilities.argmax(axis=1) == 3
    near = np.array([r["case"].text == "mow" for r in records])
    false_near = int((mine & near & (probabilities[:, 3] >= thresholds["go"].probability)).sum())
    assert false_near <= near_budget
    figures = evaluate(records, probabilities, thresholds)
    assert figures["false_commands_near_words"] == f"{false_near}/200 utterances"
    hits = int(figures["recognised"]["go"].split("/")[0])
    assert 0 < hits < 200           # the budget costs some "go"s: the near words overlap them


def test_the_word_recognised_least_gets_the_budget_first():
    """Two words with the same near words against them: the one that starts behind is lowered first,
    so the budget ends shared and neither is left at zero."""
    rng = np.random.default_rng(1)
    records, rows = [], []
    for word, k in (("go", 3), ("stop", 2)):
        for i in range(60):
            records.append({"case": Case(word, speech_tuning.VOICES[i % 10], 125, 30.0, 1.0, i), "features": 0})
            rows.append(np.eye(len(CLASSES))[k] * rng.uniform(0.5, 0.9) + 0.01)
        for i in range(240):
            records.append({"case": Case("mow" if k == 3 else "slop", speech_tuning.VOICES[i % 10], 125, 30.0, 1.0,
                                         1000 + i), "features": 0})
            rows.append(np.eye(len(CLASSES))[k] * rng.uniform(0.4, 0.8) + 0.01)
    probabilities = np.array(rows) / np.array(rows).sum(axis=1, keepdims=True)
    figures = evaluate(records, probabilities, fit_thresholds(records, probabilities))
    go, stop = (int(figures["recognised"][w].split("/")[0]) for w in ("go", "stop"))
    assert go > 0 and stop > 0 and abs(go - stop) <= 15
    budget = int(speech_tuning.MAX_FALSE_NEAR_RATE * 480)
    assert int(figures["false_commands_near_words"].split("/")[0]) <= budget


@pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng is not installed (make test installs it)")
def test_collect_gives_what_the_bundled_model_reads_and_the_fit_writes_a_model_that_loads(tmp_path, monkeypatch):
    from input_plugins.plugins.speech_classifier import load_model
    from input_plugins.plugins.speech_features import FEATURES
    chosen = [c for c in speech_tuning.cases() if c.rate == 190 and c.voice in speech_tuning.VOICES[:5]
              and c.text in ("left", "go", "lest", "dough", "seven")]
    records = speech_tuning.collect(chosen, progress=False)
    assert {r["case"] for r in records} == set(chosen)
    assert all(r["features"].shape == (FEATURES + 12,) for r in records if r["features"] is not None)
    bundled = load_model()
    assert all(part.mean.shape == (FEATURES + 12,) for part in getattr(bundled, "parts", (bundled,)))
    monkeypatch.setattr(speech_tuning, "WEIGHTS_PY", tmp_path / "weights.py")
    monkeypatch.setattr(speech_tuning, "THRESHOLDS_PY", tmp_path / "thresholds.py")
    from input_plugins.plugins import speech_thresholds
    (tmp_path / "thresholds.py").write_text(Path(speech_thresholds.__file__).read_text(encoding="utf-8"),
                                            encoding="utf-8")
    model, thresholds, figures = speech_tuning.fit(records)
    speech_tuning.write(model, thresholds, figures)
    assert "WEIGHTS = [" in (tmp_path / "weights.py").read_text(encoding="utf-8")
    written = (tmp_path / "thresholds.py").read_text(encoding="utf-8")
    assert all(f'"{w}": Threshold(probability=' in written for w in ("left", "right", "stop", "go"))
    assert set(figures["recognised"]) == {"left", "right", "stop", "go"}


def test_the_tuning_set_varies_pitch_and_says_each_command_twice_per_voice_and_rate():
    tuning = speech_tuning.cases()
    assert len({c.pitch for c in tuning}) == len(speech_tuning.PITCHES)
    for voice in speech_tuning.VOICES:
        for rate in {c.rate for c in tuning if c.voice == voice}:
            said = [c for c in tuning if c.voice == voice and c.rate == rate and c.text == "go"]
            assert len(said) == 2 and said[0].pitch != said[1].pitch


def test_perturbed_copies_keep_the_decodes_and_change_the_sound():
    rng = np.random.default_rng(5)
    t = np.arange(6000) / 16000
    audio = (3000 * np.sin(2 * np.pi * 220 * t * (1 + t))).astype(np.int16)
    audio = np.concatenate([np.zeros(3200, np.int16), audio, np.zeros(3200, np.int16)])
    audio = (audio + rng.normal(0, 20, len(audio))).astype(np.int16)
    from input_plugins.plugins.speech_classifier import verdict_features
    record = {"audio": audio, "best": "go", "llr_phone": 2.0, "llr_near": -1.0}
    record["features"] = verdict_features(audio, "go", 2.0, -1.0)
    tables = speech_tuning.perturbed_features([record, {"audio": None, "features": np.arange(3.0)}][:1])
    assert len(tables) == len(speech_tuning.PERTURBATIONS)
    for table in tables:
        assert table.shape == (1, len(record["features"]))
        assert np.array_equal(table[0, -12:], record["features"][-12:])          # the same decodes
        assert np.abs(table[0, :-12] - record["features"][:-12]).max() > 0.1      # another sound


@pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng is not installed (make test installs it)")
def test_the_cache_gives_back_the_decodes_it_kept(tmp_path):
    chosen = [c for c in speech_tuning.cases() if c.voice == speech_tuning.VOICES[1] and c.text in ("go", "seven")][:2]
    first = speech_tuning.collect(chosen, progress=False, cache=tmp_path)
    assert list(tmp_path.glob("*.pickle"))
    again = speech_tuning.collect(chosen, progress=False, cache=tmp_path)
    assert [r["case"] for r in again] == [r["case"] for r in first]
    for a, b in zip(first, again, strict=True):
        assert (a["features"] is None) == (b["features"] is None)
        if a["features"] is not None:
            assert np.array_equal(a["features"], b["features"]) and a["best"] == b["best"]


def test_the_folds_hold_each_word_out_of_its_folds_training_with_its_voices_and_homophones():
    """The out-of-fold probability of a word that is no command comes from a model that never heard that
    word, nor a word in the same text or one that sounds the same, nor the voice saying it."""
    from input_plugins.plugins.speech_recogniser import COMMANDS
    tuning = speech_tuning.cases()
    texts, voices = np.array([c.text for c in tuning]), np.array([c.voice for c in tuning])
    splits = speech_tuning.fold_split(texts, voices)
    assert len(splits) == speech_tuning.FOLDS * speech_tuning.WORD_GROUPS
    spoken = speech_tuning._pronunciations()

    def words(chosen):
        return {w for t in chosen for w in t.lower().split()} - set(COMMANDS)

    times_held = np.zeros(len(tuning), dtype=int)
    for trained, held in splits:
        assert held.any() and trained.any() and not (trained & held).any()
        times_held += held
        assert not set(voices[held]) & set(voices[trained])
        held_words, trained_words = words(set(texts[held])), words(set(texts[trained]))
        assert held_words and not held_words & trained_words
        sounds = {p for w in trained_words for p in spoken.get(w, ())}
        assert not {p for w in held_words for p in spoken.get(w, ())} & sounds
        assert set(texts[held]) & set(COMMANDS) and set(texts[trained]) >= set(COMMANDS)
    assert (times_held == 1).all()          # every utterance, commands too, held out exactly once
    groups = speech_tuning.word_groups(texts)
    assert groups["so"] == groups["sew"] and groups["good"] == groups["good morning"]


def test_a_word_group_the_fold_held_out_is_missing_from_that_folds_model(monkeypatch):
    """held_out_probabilities fits each fold on its trained utterances only: a spy model records what it got."""
    seen = []

    class Spy:
        def __init__(self, x):
            self.rows = {tuple(r) for r in x}

        def probabilities(self, x):
            assert not any(tuple(r) in self.rows for r in x)       # nothing held out was trained on
            return np.full((len(x), len(CLASSES)), 1 / len(CLASSES))

    def fit(x, labels):
        seen.append(len(x))
        return Spy(x)

    monkeypatch.setitem(speech_tuning.MODELS, "spy", fit)
    monkeypatch.setattr(speech_tuning, "perturbed_features", lambda kept: [])
    records = [{"case": Case(text, voice, 125, 30.0, 1.0, i), "features": np.array([i, 0.0])}
               for i, (text, voice) in enumerate((t, v) for v in speech_tuning.VOICES for t in ("go", "mow", "seven",
                                                                                               "rat", "okay"))]
    _, probabilities = speech_tuning.held_out_probabilities(records, "spy")
    assert not np.isnan(probabilities).any() and len(seen) <= speech_tuning.FOLDS * speech_tuning.WORD_GROUPS


def test_the_fold_helpers_examples_run():
    import doctest
    failures, tried = doctest.testmod(speech_tuning)
    assert tried > 0 and failures == 0
