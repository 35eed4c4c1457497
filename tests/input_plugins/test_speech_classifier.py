"""The speech recogniser's second stage: the utterance's features and its models (no espeak-ng needed)."""
import numpy as np
import pytest

from input_plugins.plugins import speech_classifier
from input_plugins.plugins.speech_classifier import (
    CLASSES,
    NONE,
    CombinedModel,
    LogisticModel,
    NeuralModel,
    decoder_features,
    load_model,
    mean_probabilities,
    verdict_views,
)
from input_plugins.plugins.speech_embedding import FEATURES, OFFSETS_SAMPLES


def _chirp(seconds=0.4, start_hz=300.0, end_hz=1200.0, rate=16000):
    """A voiced sound whose pitch glides: twenty harmonics, so that every mel band holds some of it."""
    t = np.arange(int(seconds * rate)) / rate
    phase = 2 * np.pi * (start_hz * t + (end_hz - start_hz) * t ** 2 / (2 * seconds)) / 4
    return 3000 * sum(np.sin(k * phase) / k for k in range(1, 21))


def _in_quiet(word, seed=0):
    rng = np.random.default_rng(seed)
    pad = np.zeros(3200)
    return np.concatenate([pad, word, pad]) + rng.normal(0, 5, len(word) + 6400)


def test_decoder_features_place_each_commands_ratios_in_its_own_slot_and_clip_infinities():
    go = decoder_features("go", 4.0, -2.0)
    assert list(go[9:12]) == [1.0, 4.0, -2.0] and not go[:9].any()
    assert not decoder_features(None, -np.inf, -np.inf).any()
    assert decoder_features("left", np.inf, -np.inf)[:3].tolist() == [1.0, 30.0, -30.0]


FITS = {"logistic": lambda x, labels: LogisticModel.fit(x, labels, penalty=1.0),
        "neural": lambda x, labels: NeuralModel.fit(x, labels, hidden=8, penalty=1.0),
        "mean": lambda x, labels: CombinedModel((FITS["logistic"](x, labels), FITS["neural"](x, labels))),
        "least": lambda x, labels: CombinedModel((FITS["logistic"](x, labels), FITS["neural"](x, labels)), "least")}


@pytest.mark.parametrize("kind", FITS)
def test_the_model_learns_five_classes_and_says_so_in_probabilities(kind):
    rng = np.random.default_rng(3)
    centres = rng.normal(0, 4, (len(CLASSES), 6))
    labels = np.repeat(np.arange(len(CLASSES)), 40)
    x = centres[labels] + rng.normal(0, 1, (len(labels), 6))
    model = FITS[kind](x, labels)
    p = model.probabilities(centres)
    if kind == "least":         # the least of each class's probabilities: at most 1 together
        assert (p.sum(axis=1) <= 1.0 + 1e-9).all() and (p >= 0).all()
    else:
        assert np.allclose(p.sum(axis=1), 1.0)
    assert list(p.argmax(axis=1)) == list(range(len(CLASSES)))
    with pytest.raises(ValueError, match="not 7"):
        model.probabilities(np.zeros((1, 7)))


def test_the_network_separates_classes_that_no_line_does():
    """Two classes in opposite quadrants (exclusive or): the logistic model cannot tell them, the network can."""
    rng = np.random.default_rng(6)
    x = rng.uniform(-1, 1, (400, 2))
    labels = np.where(x[:, 0] * x[:, 1] > 0, 0, NONE)
    linear = (LogisticModel.fit(x, labels, penalty=1.0).probabilities(x).argmax(axis=1) == labels).mean()
    network = (NeuralModel.fit(x, labels, hidden=8, penalty=0.1).probabilities(x).argmax(axis=1) == labels).mean()
    assert linear < 0.7 < 0.9 < network


@pytest.mark.parametrize("kind", FITS)
def test_the_model_written_as_source_loads_back_the_same(tmp_path, monkeypatch, kind):
    import importlib.util
    rng = np.random.default_rng(4)
    labels = np.arange(100) % len(CLASSES)
    x = rng.normal(0, 1, (100, 4)) + labels[:, None]
    model = FITS[kind](x, labels)
    path = tmp_path / "weights.py"
    path.write_text(model.to_source("test weights"), encoding="utf-8")
    spec = importlib.util.spec_from_file_location("weights", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setitem(__import__("sys").modules, "input_plugins.plugins.speech_classifier_weights", module)
    monkeypatch.setattr("input_plugins.plugins.speech_classifier_weights", module, raising=False)
    loaded = load_model()
    assert type(loaded) is type(model)
    assert np.allclose(loaded.probabilities(x), model.probabilities(x), atol=1e-4)
    if kind in ("mean", "least"):
        assert loaded.rule == kind
        assert [type(part) for part in loaded.parts] == [LogisticModel, NeuralModel]
        module.PART1_WEIGHTS = module.PART1_WEIGHTS[:-1]
    else:
        module.WEIGHTS = module.WEIGHTS[:-1]
    with pytest.raises(ValueError, match="speech_tuning --write"):
        load_model()


def test_the_bundled_model_reads_what_the_recogniser_gives_it():
    model = load_model()
    assert model is not None, "speech_classifier_weights.py is missing: python -m bench.speech_tuning --write"
    first = model.parts[0] if isinstance(model, CombinedModel) else model
    assert first.mean.shape == (FEATURES + 3 * NONE,)
    assert model.probabilities(np.zeros(FEATURES + 3 * NONE)).shape == (1, len(CLASSES))
    assert speech_classifier.CLASSES[NONE] is None


def test_an_utterance_is_read_in_three_windows_and_their_probabilities_averaged():
    audio = np.clip(_in_quiet(_chirp(0.4)), -32768, 32767).astype(np.int16)
    views = verdict_views(audio, "go", 3.0, 1.0)
    assert views.shape == (len(OFFSETS_SAMPLES), FEATURES + 3 * NONE)
    assert np.all(views[:, -3:] == views[0, -3:])                       # one decode, three windows on it
    assert np.abs(views[1, :FEATURES] - views[0, :FEATURES]).max() > 0.1

    class Fixed:
        def probabilities(self, x):
            first = np.atleast_2d(x)[:, :1]
            return np.hstack([first, 1.0 - first, np.zeros((len(first), 3))])
    rows = np.array([[0.2], [0.4], [0.9]])
    assert mean_probabilities(Fixed(), rows)[0, :2] == pytest.approx([0.5, 0.5])
    tables = [np.array([[0.0], [1.0]]), np.array([[1.0], [1.0]])]
    assert mean_probabilities(Fixed(), tables)[:, 0] == pytest.approx([0.5, 1.0])
