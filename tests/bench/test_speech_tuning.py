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


def test_fitted_thresholds_keep_each_words_false_commands_within_its_share():
    records, probabilities = _records()
    thresholds = fit_thresholds(records, probabilities)
    near_budget = int(speech_tuning.MAX_FALSE_NEAR_RATE * 200 / 4)
    mine = probabilities.argmax(axis=1) == 3
    near = np.array([r["case"].text == "mow" for r in records])
    false_near = int((mine & near & (probabilities[:, 3] >= thresholds["go"].probability)).sum())
    assert false_near <= near_budget
    figures = evaluate(records, probabilities, thresholds)
    assert figures["false_commands_near_words"] == f"{false_near}/200 utterances"
    hits = int(figures["recognised"]["go"].split("/")[0])
    assert 0 < hits < 200           # the budget costs some "go"s: the near words overlap them


@pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng is not installed (make test installs it)")
def test_collect_gives_what_the_bundled_model_reads_and_the_fit_writes_a_model_that_loads(tmp_path, monkeypatch):
    from input_plugins.plugins.speech_classifier import load_model
    from input_plugins.plugins.speech_features import FEATURES
    chosen = [c for c in speech_tuning.cases() if c.rate == 190 and c.voice in speech_tuning.VOICES[:5]
              and c.text in ("left", "go", "lest", "dough", "seven")]
    records = speech_tuning.collect(chosen, progress=False)
    assert {r["case"] for r in records} == set(chosen)
    assert all(r["features"].shape == (FEATURES + 12,) for r in records if r["features"] is not None)
    assert load_model().weights.shape[0] == FEATURES + 12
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
