"""Spoken commands, synthesized with espeak-ng: each command is found; silence and other words are not."""
import shutil
import subprocess
import wave

import numpy as np
import pytest

from input_plugins.bus import SignalBus
from input_plugins.node import Context, NodeError
from input_plugins.plugins.bus_sink import bus_graph
from input_plugins.plugins.speech import RATE_HZ, KeywordSpotter, SpeechSource, load_wav_16k

pytestmark = pytest.mark.skipif(shutil.which("espeak-ng") is None,
                                reason="espeak-ng is not installed (make test installs it: apt-get install espeak-ng)")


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


def spot(audio):
    spotter = KeywordSpotter()
    try:
        return spotter.process(audio)
    finally:
        spotter.close()


@pytest.mark.parametrize("voice", ["en", "en-us"])
@pytest.mark.parametrize("word", ["left", "right", "stop", "go"])
def test_each_command_is_recognised(tmp_path, voice, word):
    assert spot(with_room(load_wav_16k(say(tmp_path, word, voice)))) == [word]


@pytest.mark.parametrize("text", ["hello", "banana", "lift", "yes", "one two three",
                                  "please turn the lights on tomorrow morning", "the weather is nice today"])
def test_other_words_give_no_command(tmp_path, text):
    assert spot(with_room(load_wav_16k(say(tmp_path, text)))) == []


def test_silence_and_room_noise_give_no_command():
    assert spot(np.zeros(RATE_HZ * 3, dtype=np.int16)) == []
    assert spot(with_room(np.zeros(RATE_HZ * 2), seconds=0.5)) == []


def test_a_sequence_of_commands_in_one_stream(tmp_path):
    parts = [with_room(load_wav_16k(say(tmp_path, w)), seed=i) for i, w in enumerate(["left", "right", "stop"])]
    spotter = KeywordSpotter()
    found = []
    audio = np.concatenate(parts)
    for start in range(0, len(audio), 1000):     # arbitrary block sizes, as a sound card delivers
        found += spotter.process(audio[start:start + 1000])
    spotter.close()
    assert found == ["left", "right", "stop"]


def test_the_speech_source_puts_commands_on_the_bus(tmp_path):
    audio = np.concatenate([with_room(load_wav_16k(say(tmp_path, "right"))), with_room(np.zeros(1000))])
    path = tmp_path / "right_room.wav"
    with wave.open(str(path), "wb") as handle:
        handle.setnchannels(1)
        handle.setsampwidth(2)
        handle.setframerate(RATE_HZ)
        handle.writeframes(audio.tobytes())
    context = Context(bus=SignalBus())
    source = SpeechSource({"wav": str(path), "realtime": False}, context)
    graph = bus_graph([source], context)
    graph.open()
    graph.poll()
    graph.close()
    assert context.bus.value("speech.command") == "right"


def test_a_wav_that_is_not_audio_is_a_clear_error(tmp_path):
    path = tmp_path / "notes.wav"
    path.write_text("not audio")
    with pytest.raises(NodeError, match="notes.wav"):
        load_wav_16k(path)


def test_stereo_and_other_rates_are_converted(tmp_path):
    mono = load_wav_16k(say(tmp_path, "left"))
    stereo = tmp_path / "stereo44.wav"
    from scipy.signal import resample_poly
    upsampled = resample_poly(mono.astype(float), 441, 160).astype(np.int16)
    with wave.open(str(stereo), "wb") as handle:
        handle.setnchannels(2)
        handle.setsampwidth(2)
        handle.setframerate(44100)
        handle.writeframes(np.repeat(upsampled, 2).tobytes())
    assert abs(len(load_wav_16k(stereo)) - len(mono)) < 20
    assert spot(with_room(load_wav_16k(stereo))) == ["left"]
