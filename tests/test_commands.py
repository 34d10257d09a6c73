"""Text commands -> skill calls (skills/commands.py) and the `legs command` CLI for typed text."""

from __future__ import annotations

import argparse
import json
from importlib.metadata import entry_points

import pytest

import skills.cli
from skills import command_cmd
from skills.commands import MAX_QUERY_CHARS, SkillCall, UnknownCommand, parse_command

PHRASINGS = [
    # the five commands of the issue
    ("get a stain remover spray", "stain remover spray"),
    ("find the first aid kit", "first aid kit"),
    ("where is the volleyball?", "volleyball"),
    ("bring me gluten-free crackers", "gluten-free crackers"),
    ("go to the wet floor sign", "wet floor sign"),
    # natural variants
    ("could you please fetch me the red mug", "red mug"),
    ("locate my keys", "keys"),
    ("show me the kettle", "kettle"),
    ("take me to the trash can", "trash can"),
    ("I need the dish soap", "dish soap"),
    ("navigate to the fire extinguisher", "fire extinguisher"),
    ("look for the blue backpack", "blue backpack"),
    ("search for a tennis racket", "tennis racket"),
    ("Where's my phone?", "phone"),
    ("where are the paper towels", "paper towels"),
    ("where can I find the stapler?", "stapler"),
    ("Can you grab me some cookies, please?", "cookies"),
    ("please get the coffee mug for me", "coffee mug"),
    ("GET A STAIN REMOVER SPRAY!!!", "stain remover spray"),
    ("  find   the first aid kit.  ", "first aid kit"),
    ("Bring me the gluten-free crackers.", "gluten-free crackers"),
    ("I'm looking for the TV remote", "tv remote"),
    ("drive to the charging dock, thanks", "charging dock"),
    ("find Mom's mug", "mom's mug"),
    ("would you bring me an apple", "apple"),
    ("lead me to the first-aid kit", "first-aid kit"),
]


@pytest.mark.parametrize(("text", "query"), PHRASINGS)
def test_phrasings_parse_to_find_object(text, query):
    assert parse_command(text) == SkillCall(skill="find_object", query=query, text=text)


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("", "empty command"),
        ("  ?! ", "empty command"),
        ("dance for me", "unknown command"),
        ("hello robot", "unknown command"),
        ("stain remover spray", "unknown command"),  # an object without a verb is not a command
        ("get the", "no object named"),
        ("find the mug\x07", "control character U+0007"),
        ("find the mug\nrm -rf /", "control character U+000A"),
        ("find the " + "x" * (MAX_QUERY_CHARS + 1), f"limit is {MAX_QUERY_CHARS}"),
    ],
)
def test_bad_commands_say_why_and_give_examples(text, reason):
    with pytest.raises(UnknownCommand) as e:
        parse_command(text)
    assert reason in str(e.value)
    assert '"get a stain remover spray"' in str(e.value)  # the message lists example commands
    assert isinstance(e.value, ValueError)


def test_query_at_the_length_limit_is_accepted():
    query = "x" * MAX_QUERY_CHARS
    assert parse_command(f"find the {query}").query == query


def test_huge_input_is_rejected_quickly():
    with pytest.raises(UnknownCommand, match="unknown command 'x x x"):
        parse_command("x " * 200_000)  # the message quotes a shortened copy
    with pytest.raises(UnknownCommand, match="limit is"):
        parse_command("find " + "a" * 1_000_000)


def _main(argv: list[str]) -> int:
    """skills.cli.main with only the `command` group registered (loading every plugin imports torch)."""
    parser = argparse.ArgumentParser(prog="legs")
    command_cmd.register(parser.add_subparsers(dest="group", required=True))
    orig = skills.cli.build_parser
    skills.cli.build_parser = lambda: parser
    try:
        return skills.cli.main(argv)
    finally:
        skills.cli.build_parser = orig


def test_command_group_is_a_registered_plugin():
    eps = {ep.name: ep.value for ep in entry_points(group="legs.commands")}
    assert eps.get("command") == "skills.command_cmd:register"


def test_cli_prints_the_skill_call_as_json(capsys):
    assert _main(["command", "Where is the volleyball?", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["skill"] == "find_object" and out["query"] == "volleyball"
    assert out["text"] == "Where is the volleyball?" and out["source"] == "text"


def test_cli_unknown_command_exits_2_with_examples(capsys):
    assert _main(["command", "dance", "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "unknown command 'dance'" in captured.err and "find the first aid kit" in captured.err
