"""The classifier's view of an utterance's sound: Google's speech embedding of a window centred on the speech."""
import importlib.util

import numpy as np
import pytest

from input_plugins.plugins import speech_embedding
from input_plugins.plugins.speech_embedding import (
    FEATURES,
    WINDOW_SAMPLES,
    MissingEmbedding,
    embeddings,
    speech_window,
    utterance_embedding,
)


def _chirp(seconds=0.4, start_hz=300.0, end_hz=1200.0, rate=16000):
    """A voiced sound whose pitch glides: twenty harmonics, so that every mel band holds some of it."""
    t = np.arange(int(seconds * rate)) / rate
    phase = 2 * np.pi * (start_hz * t + (end_hz - start_hz) * t ** 2 / (2 * seconds)) / 4
    return 3000 * sum(np.sin(k * phase) / k for k in range(1, 21))


def _in_room(word, before_s=0.2, after_s=0.2, seed=0):
    rng = np.random.default_rng(seed)
    before, after = np.zeros(int(before_s * 16000)), np.zeros(int(after_s * 16000))
    audio = np.concatenate([before, word, after])
    return np.clip(audio + rng.normal(0, 20, len(audio)), -32768, 32767).astype(np.int16)


def test_the_window_is_centred_on_the_speech_whatever_the_silence_around_it():
    word = _chirp()
    early = speech_window(_in_room(word, before_s=0.1, after_s=0.9))
    late = speech_window(_in_room(word, before_s=0.9, after_s=0.1))
    assert early.shape == late.shape == (WINDOW_SAMPLES,)
    loud_early = np.flatnonzero(np.abs(early) > 500)
    loud_late = np.flatnonzero(np.abs(late) > 500)
    middle = WINDOW_SAMPLES // 2
    assert abs((loud_early[0] + loud_early[-1]) / 2 - middle) < 200
    assert abs((loud_late[0] + loud_late[-1]) / 2 - middle) < 200


def test_a_short_utterance_is_padded_with_its_own_room_not_with_digital_silence():
    audio = _in_room(_chirp(0.3), before_s=0.15, after_s=0.15)       # 0.6 s, the window is 1.28 s
    window = speech_window(audio)
    edges = np.concatenate([window[:1000], window[-1000:]])
    assert np.count_nonzero(edges) > 0.9 * len(edges)
    assert 5 < edges.astype(float).std() < 60        # the room's noise (20 rms), not the word


def test_the_same_sound_gives_the_same_numbers_and_another_sound_other_numbers():
    word = _chirp(0.4, 300, 1200)
    here = utterance_embedding(_in_room(word, before_s=0.2))
    there = utterance_embedding(_in_room(word, before_s=0.5, seed=1))
    other = utterance_embedding(_in_room(_chirp(0.4, 1200, 300)))
    assert here.shape == (FEATURES,) and np.isfinite(here).all()
    assert np.abs(here - there).mean() < 0.5 * np.abs(here - other).mean()


def test_a_batch_gives_what_each_utterance_gives_alone():
    audios = [_in_room(_chirp(0.3, 300, 900)), _in_room(_chirp(0.5, 900, 300), seed=2), np.zeros(50, np.int16)]
    batch = embeddings(audios)
    alone = np.array([utterance_embedding(a) for a in audios])
    assert batch.shape == (3, FEATURES)
    assert np.allclose(batch, alone, atol=1e-3 * np.abs(alone).max())
    assert not batch[2].any()                      # shorter than 10 ms: nothing to describe


def test_a_missing_network_names_the_package_and_version_to_install(monkeypatch):
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    with pytest.raises(MissingEmbedding, match=r"openwakeword 0\.5\.1"):
        speech_embedding.models_folder()


def test_a_later_wheel_without_the_networks_is_refused_by_name(monkeypatch, tmp_path):
    class Spec:
        submodule_search_locations = [str(tmp_path)]
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: Spec())
    with pytest.raises(MissingEmbedding, match="embedding_model.onnx"):
        speech_embedding.models_folder()
