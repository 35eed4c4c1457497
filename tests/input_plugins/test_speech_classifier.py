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
)
from input_plugins.plugins.speech_features import FEATURES, utterance_features


def _chirp(seconds=0.4, start_hz=300.0, end_hz=1200.0, rate=16000):
    """A voiced sound whose pitch glides: twenty harmonics, so that every mel band holds some of it."""
    t = np.arange(int(seconds * rate)) / rate
    phase = 2 * np.pi * (start_hz * t + (end_hz - start_hz) * t ** 2 / (2 * seconds)) / 4
    return 3000 * sum(np.sin(k * phase) / k for k in range(1, 21))


def _in_quiet(word, seed=0):
    rng = np.random.default_rng(seed)
    pad = np.zeros(3200)
    return np.concatenate([pad, word, pad]) + rng.normal(0, 5, len(word) + 6400)


def test_features_do_not_depend_on_the_gain_and_little_on_the_silence_around_the_word():
    word = _chirp()
    loud = utterance_features(_in_quiet(word))
    quiet = utterance_features(_in_quiet(word) * 0.25)
    padded = utterance_features(np.concatenate([np.zeros(4000), _in_quiet(word)]))
    other_sound = utterance_features(_in_quiet(_chirp(0.4, 1200, 300)))
    assert loud.shape == (FEATURES,)
    assert np.abs(loud - quiet).max() < 1e-6 * np.abs(loud).max()
    # The noise floor added under the word is drawn afresh for a longer recording: it moves the quiet
    # parts' cepstra a little, far less than another sound does.
    assert np.abs(loud - padded).max() < 0.3 * np.abs(loud - other_sound).max()
    assert np.array_equal(loud, utterance_features(_in_quiet(word)))      # the same audio, the same numbers


def test_features_tell_a_rising_sweep_from_a_falling_one_and_a_long_word_from_a_short_one():
    rising = utterance_features(_in_quiet(_chirp(0.4, 300, 1200)))
    falling = utterance_features(_in_quiet(_chirp(0.4, 1200, 300)))
    long = utterance_features(_in_quiet(_chirp(0.8, 300, 1200)))
    assert np.abs(rising - falling).max() > 1.0
    assert long[-1] - rising[-1] == pytest.approx(np.log(2), abs=0.1)     # the log duration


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


def test_the_words_first_and_last_frames_are_kept_as_they_are_and_a_short_word_is_padded():
    from input_plugins.plugins.speech_features import CEPSTRA, EDGE_FRAMES, STEPS, _edge
    frames = np.arange(3 * CEPSTRA, dtype=float).reshape(3, CEPSTRA)        # a word of three frames
    first, last = _edge(frames, 5, start=True).reshape(5, CEPSTRA), _edge(frames, 5, start=False).reshape(5, CEPSTRA)
    assert np.array_equal(first[:3], frames) and np.array_equal(first[3:], frames[[2, 2]])
    assert np.array_equal(last[2:], frames) and np.array_equal(last[:2], frames[[0, 0]])
    assert np.isfinite(utterance_features(_in_quiet(_chirp(0.05)))).all()
    rising = utterance_features(_in_quiet(_chirp(0.4, 300, 1200)))
    late = utterance_features(_in_quiet(np.concatenate([_chirp(0.4, 300, 1200), _chirp(0.06, 3000, 3000)])))
    begins = STEPS * CEPSTRA + (STEPS - 1) * CEPSTRA
    start, end = slice(begins, begins + EDGE_FRAMES * CEPSTRA), slice(begins + EDGE_FRAMES * CEPSTRA, -1)
    # A sound added at the end changes the last frames far more than the first.
    assert np.abs(late[end] - rising[end]).max() > 3 * np.abs(late[start] - rising[start]).max()
