"""Every command line a user can copy from the README, the documentation pages (the lines of their shell
blocks) and ``--help`` runs as written as far as the command line and the configs go: it parses against the ``drivemrp`` parser, and each of its
``--set KEY=VALUE`` resolves against that command's own config (an unknown key, a bad value or a refused
combination fails here, not in the user's terminal). Every ``--set`` example in a command's help is checked
against that command's config the same way."""

from __future__ import annotations

import argparse
import re
import shlex
from pathlib import Path

import pytest

from drivemrp.cli import build_parser
from drivemrp.cli_common import check_config_of
from drivemrp.errors import ConfigError

REPO = Path(__file__).resolve().parents[2]
DOC_FILES = [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]
# The generated reference pages print usage lines, not commands to run.
GENERATED = {REPO / "docs" / "reference" / "cli.md", REPO / "docs" / "reference" / "configs.md"}
SHELL_FENCES = {"bash", "sh", "shell", "console", ""}
FENCE = re.compile(r"^```(\w*)\s*$")
HELP_EXAMPLE = re.compile(r"Examples?: (drivemrp .+)$")


def fenced_commands(text: str) -> list[tuple[int, str]]:
    """(line, command) of each shell command in the fenced shell blocks of a markdown text, continuation lines
    joined, that runs ``drivemrp`` (or a launcher of one of its modules)."""
    commands, language, pending, start = [], None, "", 0
    for number, line in enumerate(text.splitlines(), 1):
        fence = FENCE.match(line.strip())
        if fence:
            language = fence.group(1) if language is None else None
            continue
        if language not in SHELL_FENCES or language is None:
            continue
        if not pending:
            start = number
        pending += line.rstrip().removesuffix("\\") + " "
        if line.rstrip().endswith("\\"):
            continue
        command, pending = pending.strip(), ""
        command = command.removeprefix(".venv/bin/")
        if command.startswith("drivemrp ") or " -m drivemrp." in command:
            commands.append((start, command))
    return commands


def documented_commands() -> list[tuple[str, str]]:
    commands = []
    for path in DOC_FILES:
        if path in GENERATED:
            continue
        text = path.read_text(encoding="utf-8")
        where = path.relative_to(REPO).as_posix()
        commands += [(f"{where}:{line}", command) for line, command in fenced_commands(text)]
    return commands


def leaf_parsers(parser: argparse.ArgumentParser, words=()):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                if any(isinstance(a, argparse._SubParsersAction) for a in sub._actions):
                    yield from leaf_parsers(sub, words + (name,))
                else:
                    yield words + (name,), sub


def help_commands() -> list[tuple[str, str]]:
    """The ``drivemrp ...`` examples in every command's description (``Example: ...; drivemrp ...``)."""
    found = []
    for words, sub in leaf_parsers(build_parser()):
        match = HELP_EXAMPLE.search(" ".join((sub.description or "").split()))
        if match:
            for command in match.group(1).split("; "):
                found.append((f"drivemrp {' '.join(words)} --help", command.strip().rstrip(".")))
    return found


def _module_command(words: list[str]) -> list[str] | None:
    """``accelerate launch ... -m drivemrp.vlm.train ARGS`` -> the drivemrp command line ARGS stand for."""
    if "-m" not in words:
        return None
    module = words[words.index("-m") + 1]
    rest = words[words.index("-m") + 2:]
    return {"drivemrp.vlm.train": ["train"], "drivemrp.vlm.predict": ["predict"]}.get(module, [None]) + rest


def check_command(command: str) -> None:
    """Parse ``command`` as the shell and then drivemrp would, and resolve its config; raises on a problem."""
    words = shlex.split(command, comments=True)
    argv = words[1:] if words[0] == "drivemrp" else _module_command(words)
    assert argv and argv[0] is not None, f"not a drivemrp command: {command}"
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:
        if exc.code == 0:   # --help
            return
        raise AssertionError(f"does not parse (argparse exit {exc.code}): {command}") from None
    check_config_of(args)


COMMANDS = documented_commands() + help_commands()


def test_the_docs_and_the_help_hold_the_commands_a_user_copies():
    places = {where.split(":")[0] for where, _ in COMMANDS}
    assert {"README.md", "docs/getting-started.md", "docs/training.md", "docs/datasets.md"} <= places
    assert sum(1 for where, _ in COMMANDS if where.endswith("--help")) >= 20
    assert any("--set mode=lora" in command for _, command in COMMANDS)   # the LoRA line, as written


@pytest.mark.parametrize("where, command", COMMANDS, ids=[f"{w}: {c[:60]}" for w, c in COMMANDS])
def test_every_documented_command_parses_and_its_config_resolves(where, command):
    try:
        check_command(command)
    except ConfigError as exc:
        raise AssertionError(f"{where}: {command}\n  config: {exc}") from None


def test_a_wrong_set_key_or_a_refused_combination_is_caught():
    with pytest.raises(ConfigError, match="layout"):
        check_command("drivemrp synth --out runs/x --set layout.lanes_ego_direction=[2,3]")   # a scenes key
    with pytest.raises(ConfigError, match="lora"):
        check_command("drivemrp train --config configs/train/tiny_cpu.yaml --set mode=lora")
    with pytest.raises(AssertionError, match="does not parse"):
        check_command("drivemrp train --confg configs/train/tiny_cpu.yaml")


def _namespace_of(parser: argparse.ArgumentParser, **given) -> argparse.Namespace:
    """The namespace a command line of ``parser`` would give, its defaults with ``given`` on top."""
    values = {action.dest: action.default for action in parser._actions if action.dest != "help"}
    values.update(parser._defaults)
    values.update(given)
    return argparse.Namespace(**values)


def _set_examples():
    for words, sub in leaf_parsers(build_parser()):
        example = sub._defaults.get("set_example")
        if example:
            yield " ".join(words), sub, example


@pytest.mark.parametrize("command, parser, example", list(_set_examples()), ids=lambda v: v if isinstance(v, str) else "")
def test_each_commands_set_example_is_a_key_of_its_own_config(command, parser, example):
    set_help = next(a.help for a in parser._actions if a.dest == "overrides")
    assert f"--set {example.split(' ')[0]}" in set_help
    key_value = example.split(" ")[0]
    extra = {"kind": "rules"} if command == "config show" else {}
    extra.update({"data": Path("runs/dataset"), "model": None} if command == "experiment ablation" else {})
    check_config_of(_namespace_of(parser, overrides=[key_value], **extra))
