"""Voice command accuracy and speed: espeak-ng speech -> PocketSphinx -> parse_command.

For each command, espeak-ng (default voice, 140 words/min) speaks it into a WAV file; the command
grammar recognizer (skills/voice.py, default vocabulary) and, as the baseline, PocketSphinx's general
English language model (open dictation, same audio preprocessing) transcribe it. Reports how many
transcripts are exact, how many parse to the right query, and the transcription time per command.

Run as ``python benchmarks/bench_voice.py`` or ``pytest benchmarks/bench_voice.py -m slow -s``.
"""

from __future__ import annotations

import os
import platform
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import pocketsphinx
import pytest

from skills import voice
from skills.commands import UnknownCommand, normalize, parse_command

COMMANDS = [
    "get a stain remover spray",
    "find the first aid kit",
    "where is the volleyball",
    "bring me gluten-free crackers",
    "go to the wet floor sign",
    "could you please fetch me the red mug",
    "locate my keys",
    "show me the kettle",
    "take me to the trash can",
    "i need the dish soap",
    "navigate to the fire extinguisher",
    "look for the backpack",
    "find the paper towels",
    "get me a coffee mug",
    "where are my shoes",
    "find the teddy bear",
    "grab the tomato soup",
    "bring me the peanut butter",
    "search for the tennis racket",
    "go to the whiteboard",
    "where is the stapler",
    "can you find the laptop",
    "bring me the orange juice",
    "find the blue mug",
    "take me to the coffee maker",
    "where's the umbrella",
    "get the scissors please",
    "locate the remote control",
    "i want some cookies",
    "find the soccer ball",
]


def _query(text: str) -> str | None:
    try:
        return parse_command(text).query
    except UnknownCommand:
        return None


def run() -> dict:
    dictation = pocketsphinx.Decoder(loglevel="FATAL")  # general English LM: the baseline
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for text in COMMANDS:
            wav = Path(tmp) / "cmd.wav"
            subprocess.run(["espeak-ng", "-w", str(wav), "-s", "140", text], check=True)
            t0 = time.perf_counter()
            heard = voice.transcribe_file(wav)
            dt = time.perf_counter() - t0
            samples, rate = voice.read_wav(wav)
            pcm = voice.to_model_rate(samples, rate)
            pcm = (pcm + np.random.default_rng(0).normal(0, voice.NOISE_FLOOR_STD, pcm.shape)).astype(
                np.int16
            )
            dictation.start_utt()
            dictation.process_raw(pcm.tobytes(), full_utt=True)
            dictation.end_utt()
            hyp = dictation.hyp()
            rows.append((text, heard, dt, hyp.hypstr if hyp else ""))
            print(f"{dt:5.2f} s  {text!r:42} -> {heard!r}   (dictation: {rows[-1][3]!r})", flush=True)
    times = np.array([r[2] for r in rows])
    return {
        "n": len(rows),
        "grammar_exact": sum(normalize(r[0]) == r[1] for r in rows),
        "grammar_right_query": sum(_query(r[1]) == _query(r[0]) for r in rows),
        "dictation_exact": sum(normalize(r[0]) == normalize(r[3]) for r in rows),
        "dictation_right_query": sum(_query(r[3]) == _query(r[0]) for r in rows),
        "transcribe_s_mean": float(times.mean()),
        "transcribe_s_max": float(times.max()),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
    }


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="espeak-ng is not installed")
def test_voice_benchmark():
    res = run()
    print(res)
    assert res["grammar_right_query"] >= 0.8 * res["n"]


if __name__ == "__main__":
    print(run())
