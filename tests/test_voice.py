"""Spoken commands (espeak-ng speech) -> PocketSphinx transcript -> the right skill call (skills/voice.py)."""

from __future__ import annotations

import json
import shutil
import subprocess
import types
import wave
from pathlib import Path

import numpy as np
import pytest
from test_commands import _main

from skills import voice
from skills.commands import parse_command

pytestmark = pytest.mark.skipif(
    shutil.which("espeak-ng") is None, reason="espeak-ng is not installed (apt install espeak-ng)"
)

SPOKEN = [
    ("get a stain remover spray", "stain remover spray"),
    ("find the first aid kit", "first aid kit"),
    ("where is the volleyball?", "volleyball"),
    ("bring me gluten-free crackers", "gluten-free crackers"),
    ("go to the wet floor sign", "wet floor sign"),
    ("could you please fetch me the red mug", "red mug"),
    ("show me the kettle", "kettle"),
    ("take me to the trash can", "trash can"),
    ("locate my keys", "keys"),
]


def write_wav(path: Path, samples: np.ndarray, rate: int, channels: int = 1, width: int = 2) -> Path:
    with wave.open(str(path), "wb") as w:
        w.setnchannels(channels)
        w.setsampwidth(width)
        w.setframerate(rate)
        w.writeframes(samples.tobytes())
    return path


@pytest.fixture(scope="module")
def speak(tmp_path_factory):
    """speak(text) -> path of an espeak-ng recording (22.05 kHz mono 16-bit, as espeak-ng writes it)."""
    folder = tmp_path_factory.mktemp("speech")

    def _speak(text: str) -> Path:
        path = folder / (text.replace(" ", "_").replace("?", "") + ".wav")
        if not path.exists():
            subprocess.run(["espeak-ng", "-w", str(path), "-s", "140", text], check=True)
        return path

    return _speak


@pytest.mark.parametrize(("text", "query"), SPOKEN)
def test_spoken_command_becomes_the_right_skill_call(speak, text, query):
    transcript = voice.transcribe_file(speak(text))
    call = parse_command(transcript)
    assert (call.skill, call.query) == ("find_object", query), f"heard {transcript!r}"


def test_16khz_file_and_chunked_stream_give_the_same_call(speak, tmp_path):
    samples, rate = voice.read_wav(speak("find the first aid kit"))
    assert rate == 22050
    pcm16k = voice.to_model_rate(samples, rate)
    assert abs(len(pcm16k) - len(samples) * 16000 / 22050) <= 1
    from_file = voice.transcribe_file(write_wav(tmp_path / "16k.wav", pcm16k, 16000))
    data = samples.tobytes()
    from_stream = voice.transcribe_stream((data[i : i + 3200] for i in range(0, len(data), 3200)), rate)
    assert parse_command(from_file).query == parse_command(from_stream).query == "first aid kit"


def test_endpointer_cuts_the_first_utterance_out_of_a_live_stream(speak):
    samples, rate = voice.read_wav(speak("show me the kettle"))
    speech = voice.to_model_rate(samples, rate)
    rng = np.random.default_rng(1)
    pause = np.zeros(16000, np.int16)
    stream = np.concatenate([pause, speech, pause, pause, speech, pause])  # two commands, 1-2 s apart
    stream = (stream + rng.normal(0, 60, len(stream))).astype(np.int16)  # a quiet room's noise floor
    ep = voice.pocketsphinx.Endpointer(sample_rate=voice.SAMPLE_RATE)
    data = stream.tobytes()
    frames = [data[i : i + ep.frame_bytes] for i in range(0, len(data) - ep.frame_bytes + 1, ep.frame_bytes)]
    utterance = voice.first_utterance(iter(frames), ep)
    n = sum(len(f) for f in utterance) // 2
    assert 0.8 * len(speech) < n < len(speech) + 32000  # one command, not both, not the whole stream
    assert parse_command(voice.transcribe_stream(utterance, voice.SAMPLE_RATE)).query == "kettle"
    cut = voice.first_utterance(iter(frames[:60]), voice.pocketsphinx.Endpointer())  # ends mid-speech
    assert 0 < sum(len(f) for f in cut) // 2 <= 60 * ep.frame_bytes // 2


def test_bad_audio_gives_clear_errors(tmp_path, speak):
    text_file = tmp_path / "notes.wav"
    text_file.write_text("not audio")
    with pytest.raises(voice.AudioFormatError, match="is not a PCM WAV file"):
        voice.transcribe_file(text_file)
    stereo = write_wav(tmp_path / "stereo.wav", np.zeros(3200, np.int16), 16000, channels=2)
    with pytest.raises(voice.AudioFormatError, match="2 channels; give a mono"):
        voice.transcribe_file(stereo)
    eight_bit = write_wav(tmp_path / "8bit.wav", np.full(1600, 128, np.uint8), 16000, width=1)
    with pytest.raises(voice.AudioFormatError, match="8-bit samples; give 16-bit"):
        voice.transcribe_file(eight_bit)
    empty = write_wav(tmp_path / "empty.wav", np.zeros(0, np.int16), 16000)
    with pytest.raises(voice.AudioFormatError, match="no audio samples"):
        voice.transcribe_file(empty)
    slow = write_wav(tmp_path / "4k.wav", np.zeros(4000, np.int16), 4000)
    with pytest.raises(voice.AudioFormatError, match="sample rate 4000 Hz is outside"):
        voice.transcribe_file(slow)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        voice.transcribe_file(tmp_path / "missing.wav")
    with pytest.raises(voice.AudioFormatError, match="even number"):
        voice.transcribe_stream([b"\x00\x01\x02"], 16000)


def test_silence_transcribes_to_nothing(tmp_path):
    assert voice.transcribe_file(write_wav(tmp_path / "quiet.wav", np.zeros(16000, np.int16), 16000)) == ""


def test_vocabulary_file_is_validated_and_configurable(tmp_path, speak):
    bad = tmp_path / "bad.txt"
    bad.write_text("# site objects\nflux capacitorz\n")
    with pytest.raises(ValueError, match="'capacitorz' is not in the PocketSphinx dictionary"):
        voice.Recognizer(bad)
    (tmp_path / "empty.txt").write_text("# nothing\n")
    with pytest.raises(ValueError, match="lists no objects"):
        voice.load_vocabulary(tmp_path / "empty.txt")
    site = tmp_path / "site.txt"
    site.write_text("kettle\ndustpan = D AH S T P AE N\n Dustpan \n")  # a word given its pronunciation
    assert voice.load_vocabulary(site).objects == ("kettle", "dustpan")
    transcript = voice.transcribe_file(speak("bring me the dustpan"), vocabulary=site)
    assert parse_command(transcript).query == "dustpan", transcript


def test_microphone_errors_are_clear(monkeypatch):
    class PortAudioError(Exception):
        pass

    def no_input(**kwargs):
        raise PortAudioError("Error querying device -1")

    fake = types.SimpleNamespace(PortAudioError=PortAudioError, check_input_settings=no_input)
    monkeypatch.setitem(__import__("sys").modules, "sounddevice", fake)
    with pytest.raises(voice.NoAudioDevice, match="no usable microphone at 16000 Hz mono"):
        voice.transcribe_microphone()


def test_cli_transcribes_audio_to_json_and_rejects_bad_files(speak, tmp_path, capsys):
    assert _main(["command", "--audio", str(speak("go to the wet floor sign")), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["skill"], out["query"], out["source"]) == ("find_object", "wet floor sign", "audio")
    assert out["transcribe_s"] > 0
    junk = tmp_path / "junk.wav"
    junk.write_bytes(b"RIFF????WAVEjunk")
    assert _main(["command", "--audio", str(junk), "--json"]) == 2
    assert "is not a PCM WAV file" in capsys.readouterr().err
