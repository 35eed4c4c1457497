"""The speech tuning set and its fit: what it holds out from the benchmark, and thresholds that keep to the budget."""
import numpy as np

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
