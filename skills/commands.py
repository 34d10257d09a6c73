"""Text commands -> skill calls: "get a stain remover spray" -> find_object(query="stain remover spray").

A command is ``[polite prefix]* verb phrase [determiner]* object [suffix]*``, e.g. "could you please fetch
me the red mug" = "could you" "please" | "fetch [me]" | "the" | "red mug". The tables below are the whole
language: the parser is one regular expression built from them, and the voice grammar (skills/voice.py)
is built from the same tables, so what can be said and what can be typed never drift apart. Every verb
phrase maps to the find_object skill. Matching is case- and punctuation-insensitive; hyphens and inner
words of the object are kept ("gluten-free crackers").
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import dataclass

# Phrase syntax: words separated by spaces, "[word]" = optional word (also valid JSGF).
VERB_PHRASES: tuple[str, ...] = (
    "get [me]",
    "fetch [me]",
    "grab [me]",
    "bring [me]",
    "find [me]",
    "locate",
    "show me",
    "where is",
    "where are",
    "where's",
    "where can i find",
    "go to",
    "take me to",
    "lead me to",
    "navigate to",
    "drive to",
    "look for",
    "search for",
    "i need",
    "i want",
    "i'm looking for",
)
POLITE_PREFIXES: tuple[str, ...] = ("please", "could you", "can you", "would you", "will you")
DETERMINERS: tuple[str, ...] = ("a", "an", "the", "some", "my", "our", "your")
SUFFIXES: tuple[str, ...] = ("please", "for me", "thanks", "thank you")
EXAMPLES: tuple[str, ...] = (
    "get a stain remover spray",
    "find the first aid kit",
    "where is the volleyball?",
    "bring me gluten-free crackers",
    "go to the wet floor sign",
)
MAX_QUERY_CHARS = 100  # an object description, not a paragraph; longer input is a mistake or an attack


class UnknownCommand(ValueError):
    """The text is not a command this robot understands; the message says why and gives examples."""


@dataclass(frozen=True)
class SkillCall:
    """A parsed command: the skill to run, its query (the object description) and the original text."""

    skill: str
    query: str
    text: str


def phrase_regex(phrase: str) -> str:
    """Regex for a table phrase followed by whitespace: "bring [me]" -> ``bring\\s+(?:me\\s+)?``."""
    out = []
    for word in phrase.split():
        if word.startswith("[") and word.endswith("]"):
            out.append(rf"(?:{re.escape(word[1:-1])}\s+)?")
        else:
            out.append(rf"{re.escape(word)}\s+")
    return "".join(out)


def _alternatives(phrases: tuple[str, ...]) -> str:
    # Longest first so "where can i find" wins over a shorter prefix of it.
    return "|".join(phrase_regex(p) for p in sorted(phrases, key=len, reverse=True))


_COMMAND = re.compile(
    rf"(?:{_alternatives(POLITE_PREFIXES)})*"
    rf"(?:{_alternatives(VERB_PHRASES)})"
    rf"(?:{_alternatives(DETERMINERS)})*"
    r"(?P<query>.+?)\s+"  # normalize() appends one space so every table word ends in whitespace
    rf"(?:{_alternatives(SUFFIXES)})*"
)


def normalize(text: str) -> str:
    """Lower-case, punctuation to spaces (keeping hyphens and apostrophes inside words), one space apart."""
    text = text.lower().replace("\u2019", "'")
    text = re.sub(r"[^\w\s'-]|_", " ", text)
    words = (w.strip("'-") for w in text.split())
    return " ".join(w for w in words if w)


def _shorten(text: str, n: int = 60) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


def _unknown(reason: str) -> UnknownCommand:
    examples = "; ".join(f'"{e}"' for e in EXAMPLES)
    return UnknownCommand(f"{reason}. Try a command like {examples}.")


def parse_command(text: str) -> SkillCall:
    """Parse a typed or transcribed command into a skill call.

    Raises UnknownCommand (with example commands) for empty or unrecognised text, control characters,
    or an object description longer than MAX_QUERY_CHARS.
    """
    for i, ch in enumerate(text):
        if unicodedata.category(ch) == "Cc":
            raise _unknown(f"command contains the control character U+{ord(ch):04X} at position {i}")
    norm = normalize(text)
    if not norm:
        raise _unknown("empty command")
    m = _COMMAND.fullmatch(norm + " ")
    if m is None:
        raise _unknown(f"unknown command {_shorten(text)!r}")
    query = m["query"]
    if all(w in DETERMINERS for w in query.split()):
        raise _unknown(f"no object named in {_shorten(text)!r}")
    if len(query) > MAX_QUERY_CHARS:
        raise _unknown(f"the object description is {len(query)} characters; the limit is {MAX_QUERY_CHARS}")
    return SkillCall(skill="find_object", query=query, text=text)
