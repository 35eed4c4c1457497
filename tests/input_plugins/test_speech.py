"""Spoken commands, synthesized with espeak-ng: commands are found, near words and sentences are not, the
command is known within 300 ms of the word's end (audio time), and the CLI reads any recording."""
import json
import shutil
import subprocess
import wave

import numpy as np
import pytest

from input_plugins.__main__ import main
from input_plugins.bus import SignalBus
from input_plugins.node import Context, NodeError
from input_plugins.plugins.bus_sink import bus_graph
from input_plugins.plugins.speech import (
    CHUNK_SAMPLES,
    CommandSpotter,
    RecognitionWorker,
    SpeechSource,
    WavError,
    load_wav_16k,
)
from input_plugins.plugins.speech_recogniser import CommandRecogniser
from input_plugins.plugins.speech_segmenter import RATE_HZ
from input_plugins.plugins.speech_thresholds import Threshold

pytestmark = pytest.mark.skipif(shutil.which("espeak-ng") is None,
                                reason="espeak-ng is not installed (make test installs it: apt-get install espeak-ng)")

# Known misses, reported by `python -m bench speech`: the classifier's probability for espeak-ng en's "go"
# at 175 words a minute stays below its threshold (the tuning set's "dough", "goal" and "note" sit as
# high). Strict: a test fails once its word is recognised, and the list must shrink.
MISSED = {("go", "en")}


def commands(voice, *words):
    return [pytest.param(w, marks=pytest.mark.xfail(strict=True, reason=f"espeak-ng {voice}'s {w!r} is below "
                                                    "its threshold (see the speech benchmark)"))
            if (w, voice) in MISSED else w for w in words]


@pytest.fixture(scope="module")
def recogniser():
    shared = CommandRecogniser()
    yield shared
    shared.close()


def say(tmp_path, text, voice="en", speed=175):
    path = tmp_path / f"{voice}-{speed}-{text.replace(' ', '_')[:30]}.wav"
    subprocess.run(["espeak-ng", "-v", voice, "-s", str(speed), "-w", str(path), text], check=True,
                   capture_output=True)
    return path


def with_room(audio, seconds=0.5, seed=1):
    """Half a second of quiet room noise around the word, as a microphone hears it."""
    pad = np.zeros(int(seconds * RATE_HZ))
    signal = np.concatenate([pad, audio.astype(float), pad])
    signal += np.random.default_rng(seed).normal(0, 30, len(signal))
    return np.clip(signal, -32768, 32767).astype(np.int16)


def spot(audio, recogniser):
    spotter = CommandSpotter(recogniser=recogniser)
    return [c.word for c in spotter.process(audio) + spotter.flush()]


def write_wav(path, audio, rate=RATE_HZ, channels=1, width=2):
    with wave.open(str(path), "wb") as handle:
        handle.setnchannels(channels)
        handle.setsampwidth(width)
        handle.setframerate(rate)
        handle.writeframes(audio.tobytes())
    return path


@pytest.mark.parametrize("word", commands("en", "left", "right", "stop", "go"))
def test_each_command_is_recognised_en(tmp_path, recogniser, word):
    assert spot(with_room(load_wav_16k(say(tmp_path, word, "en"))), recogniser) == [word]


@pytest.mark.parametrize("word", commands("en-us", "left", "right", "stop", "go"))
def test_each_command_is_recognised_en_us(tmp_path, recogniser, word):
    assert spot(with_room(load_wav_16k(say(tmp_path, word, "en-us"))), recogniser) == [word]


@pytest.mark.parametrize("text", ["light", "top", "leg", "no"])
def test_near_words_give_no_command(tmp_path, recogniser, text):
    assert spot(with_room(load_wav_16k(say(tmp_path, text))), recogniser) == []


@pytest.mark.parametrize("text", ["hello", "banana", "yes", "one two three",
                                  "please turn the lights on tomorrow morning", "the weather is nice today"])
def test_other_words_and_sentences_give_no_command(tmp_path, recogniser, text):
    assert spot(with_room(load_wav_16k(say(tmp_path, text))), recogniser) == []


def test_silence_and_room_noise_give_no_command(recogniser):
    assert spot(np.zeros(RATE_HZ * 3, dtype=np.int16), recogniser) == []
    assert spot(with_room(np.zeros(RATE_HZ * 2), seconds=0.5), recogniser) == []


def test_a_sequence_of_commands_in_one_stream(tmp_path, recogniser):
    parts = [with_room(load_wav_16k(say(tmp_path, w)), seed=i) for i, w in enumerate(["left", "right", "stop"])]
    spotter = CommandSpotter(recogniser=recogniser)
    found = []
    audio = np.concatenate(parts)
    for start in range(0, len(audio), 1000):     # arbitrary block sizes, as a sound card delivers
        found += spotter.process(audio[start:start + 1000])
    assert [c.word for c in found] == ["left", "right", "stop"]
    assert [c.end_s for c in found] == sorted(c.end_s for c in found)


@pytest.mark.parametrize("word", commands("en", "left", "right", "stop", "go"))
def test_a_command_is_known_within_300_ms_of_the_words_end(tmp_path, recogniser, word):
    """Audio time, fed in 20 ms blocks: from the last loud 20 ms of the voice to the block that yields it."""
    voice = load_wav_16k(say(tmp_path, word, "en")).astype(float)
    chunks = voice[: len(voice) - len(voice) % CHUNK_SAMPLES].reshape(-1, CHUNK_SAMPLES)
    voice_end_s = 0.5 + (np.flatnonzero(np.sqrt((chunks ** 2).mean(axis=1)) > 300)[-1] + 1) * CHUNK_SAMPLES / RATE_HZ
    audio = with_room(voice, seconds=0.5)
    spotter = CommandSpotter(recogniser=recogniser)
    for start in range(0, len(audio), CHUNK_SAMPLES):
        found = spotter.process(audio[start:start + CHUNK_SAMPLES])
        if found:
            known_s = (start + CHUNK_SAMPLES) / RATE_HZ
            break
    else:
        pytest.fail(f"{word!r} was not recognised")
    assert found[0].word == word
    assert 0.0 <= known_s - voice_end_s <= 0.300
    assert abs(found[0].end_s - voice_end_s) <= 0.05


def test_a_verdict_depends_on_its_utterance_alone(tmp_path, recogniser):
    """The front end's noise estimate starts afresh for every decode: what was said before changes nothing."""
    audio = with_room(load_wav_16k(say(tmp_path, "left")))
    first = recogniser.recognise(audio)
    for text in ["banana", "stop", "please turn the lights on"]:
        recogniser.recognise(with_room(load_wav_16k(say(tmp_path, text, "en+f3"))))
    again = recogniser.recognise(audio)
    assert (again.word, again.llr_phone, again.llr_near, again.probability) == \
        (first.word, first.llr_phone, first.llr_near, first.probability)


def test_thresholds_of_another_shape_are_a_clear_error(tmp_path):
    path = write_wav(tmp_path / "quiet.wav", np.zeros(RATE_HZ, dtype=np.int16))
    source = SpeechSource({"wav": str(path), "thresholds": {"go": {"phone": -20, "near": -5}}}, Context())
    with pytest.raises(NodeError, match="probability"):
        source.open()


def test_a_stricter_threshold_turns_a_command_away(tmp_path):
    """The per-word threshold is what decides: above any probability, nothing passes."""
    audio = with_room(load_wav_16k(say(tmp_path, "right")))
    strict = CommandRecogniser({"right": Threshold(probability=1.01)})
    try:
        verdict = strict.recognise(audio)
    finally:
        strict.close()
    assert verdict.classified == "right" and verdict.word is None


def test_the_speech_source_puts_commands_on_the_bus(tmp_path):
    audio = np.concatenate([with_room(load_wav_16k(say(tmp_path, "right"))), with_room(np.zeros(1000))])
    path = write_wav(tmp_path / "right_room.wav", audio)
    context = Context(bus=SignalBus())
    source = SpeechSource({"wav": str(path), "realtime": False}, context)
    graph = bus_graph([source], context)
    graph.open()
    graph.poll()
    graph.close()
    assert context.bus.value("speech.command") == "right"


class _SlowSpotter:
    """Stands for a recogniser that is busy: it holds every block until released."""

    def __init__(self):
        import threading
        self.release = threading.Event()
        self.blocks = 0

    def process(self, block):
        self.release.wait(10.0)
        self.blocks += 1
        return []


def test_the_worker_queue_is_bounded_and_counts_what_it_drops():
    spotter = _SlowSpotter()
    worker = RecognitionWorker(spotter, max_blocks=3)
    accepted = [worker.put(np.zeros(CHUNK_SAMPLES, dtype=np.int16)) for _ in range(10)]
    spotter.release.set()
    worker.audio.join()
    worker.stop()
    # One block may already be with the recogniser; the queue holds three more; the rest is dropped.
    assert accepted.count(False) == worker.dropped >= 6
    assert spotter.blocks == accepted.count(True)


def test_a_realtime_wav_is_recognised_in_the_worker_while_the_graph_polls(tmp_path):
    """The graph's poll never decodes: it hands the audio over and takes what the worker found."""
    audio = np.concatenate([with_room(load_wav_16k(say(tmp_path, "left"))), with_room(np.zeros(1000))])
    path = write_wav(tmp_path / "left_room.wav", audio)
    now = {"s": 0.0}
    context = Context(bus=SignalBus(), clock=lambda: now["s"])
    source = SpeechSource({"wav": str(path), "realtime": True}, context)
    graph = bus_graph([source], context)
    graph.open()
    for _ in range(int(len(audio) / RATE_HZ / 0.02) + 5):     # stepped clock: 20 ms of audio a poll
        now["s"] += 0.02
        graph.poll()
    source.worker.audio.join()               # the worker has decoded all it was given
    graph.poll()                             # ... and the next poll publishes it
    assert source.finished
    graph.close()
    assert context.bus.value("speech.command") == "left"
    assert source.dropped == 0


def test_a_wav_that_is_not_audio_is_a_clear_error(tmp_path):
    path = tmp_path / "notes.wav"
    path.write_text("not audio")
    with pytest.raises(WavError, match="notes.wav"):
        load_wav_16k(path)
    with pytest.raises(NodeError, match="notes.wav"):
        SpeechSource({"wav": str(path)}, Context()).open()


def test_stereo_and_other_rates_are_converted(tmp_path):
    from scipy.signal import resample_poly
    mono = load_wav_16k(say(tmp_path, "left"))
    upsampled = resample_poly(mono.astype(float), 441, 160).astype(np.int16)
    stereo = write_wav(tmp_path / "stereo44.wav", np.repeat(upsampled, 2), rate=44100, channels=2)
    assert abs(len(load_wav_16k(stereo)) - len(mono)) < 20


def test_the_cli_prints_the_commands_of_a_stereo_44k_recording(tmp_path, capsys):
    from scipy.signal import resample_poly
    parts = [with_room(load_wav_16k(say(tmp_path, w, "en")), seed=i) for i, w in enumerate(["left", "right"])]
    audio16 = np.concatenate(parts)
    audio44 = np.clip(resample_poly(audio16.astype(float), 441, 160), -32768, 32767).astype(np.int16)
    path = write_wav(tmp_path / "clinic.wav", np.repeat(audio44, 2), rate=44100, channels=2)
    assert main(["speech", str(path)]) == 0
    out = capsys.readouterr().out
    result = json.loads(out)                 # exactly one JSON object
    assert list(result) == ["commands"]
    assert [c["word"] for c in result["commands"]] == ["left", "right"]
    first_s, second_s = (c["end_s"] for c in result["commands"])
    assert 0.5 < first_s < len(parts[0]) / RATE_HZ < second_s < len(audio16) / RATE_HZ


@pytest.mark.parametrize("width", [1, 3])
def test_the_cli_refuses_other_sample_widths_naming_the_file_and_the_fix(tmp_path, capsys, width):
    path = write_wav(tmp_path / f"mic{8 * width}.wav", np.zeros(16000 * width, dtype=np.uint8), width=width)
    assert main(["speech", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert f"mic{8 * width}.wav" in captured.err and f"{8 * width}-bit" in captured.err and "16-bit" in captured.err


def test_the_cli_refuses_a_file_that_is_not_a_wav(tmp_path, capsys):
    path = tmp_path / "notes.wav"
    path.write_text("not audio")
    assert main(["speech", str(path)]) == 2
    assert "notes.wav" in capsys.readouterr().err
