"""Speech -> command text with PocketSphinx (offline, English acoustic model shipped with the wheel).

Open dictation with PocketSphinx's general English language model gets almost no command right on
synthetic (espeak-ng) speech (docs/commands.md), so the decoder uses a JSGF grammar instead: the
command phrases of skills/commands.py followed by one object name from the deployment's vocabulary file
(skills/vocabulary.txt by default). The transcript therefore always parses with
``skills.commands.parse_command``; a vocabulary miss comes back as the closest listed object (or "").

Audio is 16-bit signed little-endian mono PCM. The acoustic model is 16 kHz; other rates are resampled.
"""

from __future__ import annotations

import functools
import math
import threading
import wave
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pocketsphinx
from scipy.signal import resample_poly

from skills.commands import DETERMINERS, POLITE_PREFIXES, SUFFIXES, VERB_PHRASES, normalize

SAMPLE_RATE = 16000  # Hz, the rate of PocketSphinx's en-us acoustic model
MIN_SAMPLE_RATE, MAX_SAMPLE_RATE = 8000, 192000
DEFAULT_VOCABULARY = Path(__file__).with_name("vocabulary.txt")
# Digital silence (exact zeros, as in synthesized or edited files) makes the log-energy features and
# the cepstral mean of the utterance degenerate; a faint noise floor (-72 dBFS, below any real
# microphone's) fixes that; PocketSphinx's own `dither` (1 LSB) is too weak (docs/commands.md).
NOISE_FLOOR_STD = 8.0  # in 16-bit sample units
# The acoustic model expects an utterance to start and end in silence; endpointed audio is cut tight
# (without it, "show me the kettle" cut by the endpointer decoded as "show me the kettle for"; 0.25 s
# cost accuracy on whole files).
PAD_SECONDS = 0.1


class AudioFormatError(ValueError):
    """The audio is not something we can decode (not WAV, stereo, not 16-bit, bad rate, empty)."""


class NoAudioDevice(RuntimeError):
    """No microphone is available (no PortAudio library, no input device, or it refused the format)."""


@dataclass(frozen=True)
class Vocabulary:
    """Object names the recognizer can hear, and pronunciations for words not in the dictionary."""

    objects: tuple[str, ...]
    pronunciations: dict[str, str]


def load_vocabulary(path: str | Path) -> Vocabulary:
    """Read a vocabulary file: one object name per line, ``word = PHONES`` pronunciation lines, # comments."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as e:
        raise FileNotFoundError(f"cannot read vocabulary file {path}: {e.strerror}") from e
    objects: dict[str, None] = {}  # ordered set
    pronunciations: dict[str, str] = {}
    for n, line in enumerate(lines, 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if "=" in line:
            word, phones = (s.strip() for s in line.split("=", 1))
            if not word or " " in word or not phones:
                raise ValueError(f"{path}:{n}: a pronunciation line is 'word = PHONES', got {line!r}")
            pronunciations[word.lower()] = phones.upper()
        elif name := normalize(line):
            objects[name] = None
        else:
            raise ValueError(f"{path}:{n}: {line!r} is not an object name")
    if not objects:
        raise ValueError(f"vocabulary file {path} lists no objects")
    return Vocabulary(tuple(objects), pronunciations)


def command_grammar(vocabulary: Vocabulary) -> str:
    """JSGF grammar of ``[polite [polite]] verb [determiner] object [suffix]`` from the parser tables."""

    def rule(phrases: Iterable[str]) -> str:
        return " | ".join(phrases)

    return (
        "#JSGF V1.0;\ngrammar legs;\n"
        # At most one determiner and suffix: repeats of short words are the typical insertion errors.
        "public <command> = [<polite> [<polite>]] <verb> [<det>] <object> [<suffix>];\n"
        f"<polite> = {rule(POLITE_PREFIXES)};\n"
        f"<verb> = {rule(VERB_PHRASES)};\n"
        f"<det> = {rule(DETERMINERS)};\n"
        f"<object> = {rule(vocabulary.objects)};\n"
        f"<suffix> = {rule(SUFFIXES)};\n"
    )


class Recognizer:
    """A PocketSphinx decoder restricted to the command grammar; ``transcribe`` is thread-safe."""

    def __init__(self, vocabulary_path: str | Path = DEFAULT_VOCABULARY):
        self.vocabulary = load_vocabulary(vocabulary_path)
        grammar = command_grammar(self.vocabulary)
        self._decoder = pocketsphinx.Decoder(lm=None, loglevel="FATAL")  # dictionary + acoustic model only
        phrases = (*POLITE_PREFIXES, *VERB_PHRASES, *DETERMINERS, *SUFFIXES, *self.vocabulary.objects)
        for word in sorted({w.strip("[]") for phrase in phrases for w in phrase.split()}):
            self._add_pronunciation(word, vocabulary_path)
        self._decoder.add_jsgf_string("commands", grammar)
        self._decoder.activate_search("commands")
        self._lock = threading.Lock()

    def _add_pronunciation(self, word: str, vocabulary_path: str | Path) -> None:
        known = self._decoder.lookup_word(word) is not None
        phones = self.vocabulary.pronunciations.get(word)
        if phones is not None:
            if known:
                raise ValueError(
                    f"{vocabulary_path}: {word!r} has a pronunciation line but is already in the dictionary"
                )
        elif known:
            return
        elif "-" in word and all(self._decoder.lookup_word(p) for p in word.split("-")):
            phones = " ".join(self._decoder.lookup_word(p) for p in word.split("-"))
        else:
            raise ValueError(
                f"{vocabulary_path}: the word {word!r} is not in the PocketSphinx dictionary; spell it as "
                f"dictionary words or add a line '{word} = PHONES' (CMU ARPABET phones)"
            )
        try:
            self._decoder.add_word(word, phones)
        except RuntimeError as e:
            raise ValueError(f"{vocabulary_path}: bad pronunciation {phones!r} for {word!r}") from e

    def transcribe(self, samples: np.ndarray) -> str:
        """Decode one utterance. samples: (N,) int16 mono at SAMPLE_RATE. Returns "" when nothing matched."""
        pad = np.zeros(round(PAD_SECONDS * SAMPLE_RATE))
        padded = np.concatenate([pad, samples.astype(np.float64), pad])
        rng = np.random.default_rng(0)  # fixed: the same audio always gives the same transcript
        noisy = padded + rng.normal(0.0, NOISE_FLOOR_STD, padded.shape)
        pcm = np.clip(np.round(noisy), -32768, 32767).astype("<i2").tobytes()
        with self._lock:
            self._decoder.start_utt()
            self._decoder.process_raw(pcm, full_utt=True)
            self._decoder.end_utt()
            hyp = self._decoder.hyp()
        return hyp.hypstr if hyp is not None else ""


@functools.lru_cache(maxsize=4)
def get_recognizer(vocabulary_path: str | Path = DEFAULT_VOCABULARY) -> Recognizer:
    """The shared recognizer for a vocabulary file (building one loads the dictionary, ~0.5 s)."""
    return Recognizer(vocabulary_path)


def to_model_rate(samples: np.ndarray, sample_rate: int) -> np.ndarray:
    """Resample (N,) int16 audio to SAMPLE_RATE (polyphase, anti-aliased) -> (M,) int16."""
    if not (MIN_SAMPLE_RATE <= sample_rate <= MAX_SAMPLE_RATE):
        raise AudioFormatError(
            f"sample rate {sample_rate} Hz is outside {MIN_SAMPLE_RATE}-{MAX_SAMPLE_RATE} Hz"
        )
    if sample_rate == SAMPLE_RATE:
        return samples
    g = math.gcd(SAMPLE_RATE, sample_rate)
    out = resample_poly(samples.astype(np.float64), SAMPLE_RATE // g, sample_rate // g)
    return np.clip(np.round(out), -32768, 32767).astype(np.int16)


def read_wav(path: str | Path) -> tuple[np.ndarray, int]:
    """Read a mono 16-bit PCM WAV file -> ((N,) int16 samples, sample rate in Hz)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"audio file {path} does not exist")
    try:
        with wave.open(str(path), "rb") as w:
            channels, width, rate, n = w.getnchannels(), w.getsampwidth(), w.getframerate(), w.getnframes()
            data = w.readframes(n)
    except (wave.Error, EOFError) as e:
        raise AudioFormatError(f"{path} is not a PCM WAV file ({e})") from e
    if channels != 1:
        raise AudioFormatError(f"{path} has {channels} channels; give a mono recording")
    if width != 2:
        raise AudioFormatError(f"{path} has {8 * width}-bit samples; give 16-bit PCM")
    if n == 0:
        raise AudioFormatError(f"{path} holds no audio samples")
    return np.frombuffer(data, dtype="<i2").astype(np.int16), rate


def transcribe_file(path: str | Path, *, vocabulary: str | Path = DEFAULT_VOCABULARY) -> str:
    """Transcribe a mono 16-bit WAV file (16 kHz, or resampled to it) -> command text ("" if none)."""
    samples, rate = read_wav(path)
    return get_recognizer(vocabulary).transcribe(to_model_rate(samples, rate))


def transcribe_stream(
    chunks: Iterable[bytes], sample_rate: int, *, vocabulary: str | Path = DEFAULT_VOCABULARY
) -> str:
    """Transcribe one utterance given as chunks of 16-bit little-endian mono PCM -> command text.

    The decoder runs on the whole utterance when the stream ends (batch cepstral mean normalisation is
    more accurate than live; a command takes ~0.2-0.5 s to decode), so end the stream at the end of speech
    (``first_utterance`` does that for live audio).
    """
    data = b"".join(chunks)
    if len(data) % 2:
        raise AudioFormatError(f"the stream has {len(data)} bytes; 16-bit PCM needs an even number")
    if not data:
        raise AudioFormatError("the stream holds no audio samples")
    samples = np.frombuffer(data, dtype="<i2").astype(np.int16)
    return get_recognizer(vocabulary).transcribe(to_model_rate(samples, sample_rate))


def first_utterance(frames: Iterable[bytes], endpointer: pocketsphinx.Endpointer) -> list[bytes]:
    """The speech frames of the first utterance in a stream of ``endpointer.frame_bytes`` frames.

    Stops reading at the end of that utterance (voice activity detection), so a live stream can be cut.
    """
    speech: list[bytes] = []
    started = False
    for frame in frames:
        out = endpointer.process(frame)
        if out is not None:
            speech.append(out)
        if endpointer.in_speech:
            started = True
        elif started:
            return speech
    if endpointer.in_speech:  # the stream ended mid-speech: flush the endpointer's window
        tail = endpointer.end_stream(b"\0\0")  # it needs a non-empty final frame: one silent sample
        if tail:
            speech.append(tail)
    return speech


def transcribe_microphone(*, max_seconds: float = 10.0, vocabulary: str | Path = DEFAULT_VOCABULARY) -> str:
    """Listen on the default microphone for one spoken command (at most ``max_seconds``) -> its text."""
    try:
        import sounddevice as sd  # imported here: it needs the PortAudio C library, absent on most servers
    except OSError as e:
        raise NoAudioDevice(f"no audio input: {e} (install PortAudio, e.g. apt install libportaudio2)") from e
    try:
        sd.check_input_settings(samplerate=SAMPLE_RATE, channels=1, dtype="int16")
    except (sd.PortAudioError, ValueError) as e:
        raise NoAudioDevice(f"no usable microphone at {SAMPLE_RATE} Hz mono: {e}") from e
    endpointer = pocketsphinx.Endpointer(sample_rate=SAMPLE_RATE)
    n_samples = endpointer.frame_bytes // 2
    n_frames = math.ceil(max_seconds / endpointer.frame_length)
    with sd.RawInputStream(samplerate=SAMPLE_RATE, channels=1, dtype="int16", blocksize=n_samples) as mic:
        speech = first_utterance((bytes(mic.read(n_samples)[0]) for _ in range(n_frames)), endpointer)
    if not speech:
        return ""
    return transcribe_stream(speech, SAMPLE_RATE, vocabulary=vocabulary)
