"""``legs command "TEXT" | --audio FILE.wav | --mic``: parse a text or spoken command into a skill call."""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path

from skills import voice
from skills.cli import EXIT_FAILED, EXIT_OK, UsageError, print_json
from skills.commands import UnknownCommand, parse_command


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "command",
        help="parse a text or voice command into a skill call",
        description='Parse a command ("get a stain remover spray") into a skill call. Speech (--audio, '
        "--mic) is transcribed offline with PocketSphinx against the command grammar and the object "
        "vocabulary, then parsed the same way. Exit 2 for an unknown command or bad audio.",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("text", nargs="?", help='the command, e.g. "find the first aid kit"')
    src.add_argument("--audio", type=Path, metavar="FILE.wav", help="a mono 16-bit WAV recording")
    src.add_argument("--mic", action="store_true", help="listen for one command on the default microphone")
    p.add_argument(
        "--vocabulary",
        type=Path,
        default=voice.DEFAULT_VOCABULARY,
        help="object vocabulary for speech (default: skills/vocabulary.txt)",
    )
    p.add_argument("--max-seconds", type=float, default=10.0, help="longest --mic recording (default 10)")
    p.add_argument("--json", action="store_true", help="print the skill call as JSON on stdout")
    p.set_defaults(func=run_command)


def run_command(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.max_seconds) and args.max_seconds > 0):
        raise UsageError(f"--max-seconds must be a finite number > 0, got {args.max_seconds}")
    transcribe_s = None
    if args.text is not None:
        text, source = args.text, "text"
    else:
        t0 = time.perf_counter()
        try:
            if args.mic:
                source = "mic"
                text = voice.transcribe_microphone(max_seconds=args.max_seconds, vocabulary=args.vocabulary)
            else:
                source = "audio"
                text = voice.transcribe_file(args.audio, vocabulary=args.vocabulary)
        except voice.NoAudioDevice as e:
            print(f"legs command: {e}", file=sys.stderr)
            return EXIT_FAILED
        except (FileNotFoundError, ValueError) as e:  # bad audio (AudioFormatError) or vocabulary file
            raise UsageError(str(e)) from e
        transcribe_s = time.perf_counter() - t0
        if not text:
            raise UsageError(f"no command recognised in the {source} input")
    try:
        call = parse_command(text)
    except UnknownCommand as e:
        raise UsageError(str(e)) from e
    if args.json:
        print_json({**asdict(call), "source": source, "transcribe_s": transcribe_s})
    else:
        heard = f" (heard {text!r})" if source != "text" else ""
        print(f"{call.skill}(query={call.query!r}){heard}")
    return EXIT_OK
