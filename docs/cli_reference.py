"""Write docs/cli.md, the command-line reference, from the argparse parsers of the installed commands.

    python docs/cli_reference.py            # rewrite docs/cli.md
    python docs/cli_reference.py --check    # exit 1 if docs/cli.md is out of date

The commands are the `slidequad-*` entries of pyproject.toml's [project.scripts]; each is followed
to the module its entry point names, wherever that module lives, and the module's parser builders
(module-level functions named `*parser` that take no argument) are asked for their parsers. Every
option, its argument, default and help is read from the parser objects, subcommands included, so
the page shows what `--help` shows and does not depend on the terminal's width or argparse's
layout of the day.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import sys
import tomllib
from pathlib import Path
from generated_page import write_or_check  # docs/, the script's own folder

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "cli.md"
FIRST = ("slidequad-sitl", "slidequad-gcs", "slidequad-paper", "slidequad-campaign")  # then any other


def entry_points() -> dict[str, str]:
    """Command name -> "module:function", from pyproject.toml (the source of truth, installed or not)."""
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    names = sorted((n for n in scripts if n.startswith("slidequad-")),
                   key=lambda n: (FIRST.index(n) if n in FIRST else len(FIRST), n))
    return {name: scripts[name] for name in names}


def parsers_of(target: str) -> list[argparse.ArgumentParser]:
    module = importlib.import_module(target.split(":")[0])
    builders = [f for name, f in vars(module).items()
                if name.endswith("parser") and inspect.isfunction(f) and f.__module__ == module.__name__
                and all(p.default is not p.empty for p in inspect.signature(f).parameters.values())]
    found = [parser for parser in (f() for f in sorted(builders, key=lambda f: f.__code__.co_firstlineno))
             if isinstance(parser, argparse.ArgumentParser)]
    if not found:
        raise SystemExit(f"{target}: its module {module.__name__} has no parser builder (a function *parser())")
    return found


def _help(action: argparse.Action, prog: str) -> str:
    text = action.help or ""
    if "%" in text:
        params = dict(vars(action), prog=prog)
        params.update(choices=", ".join(map(str, action.choices)) if action.choices else "")
        text = text % params
    return " ".join(text.split()).replace("|", "\\|")


def _default(action: argparse.Action) -> str:
    value = action.default
    if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction, argparse._HelpAction,
                           argparse._VersionAction)) or value in (None, argparse.SUPPRESS, [], ()):
        return ""
    if isinstance(value, (str, int, float, Path)):
        return f"`{value}`"
    if isinstance(value, tuple) and all(isinstance(v, (int, float)) for v in value):
        return f"`{','.join(f'{v:g}' for v in value)}`"
    return ""  # an object: its help says what it is


def _argument(action: argparse.Action) -> str:
    if action.nargs == 0 or (not action.option_strings and action.metavar is None):
        return ""
    if action.metavar is not None:
        metavar = action.metavar if isinstance(action.metavar, str) else " ".join(action.metavar)
    elif action.choices is not None:
        metavar = "{" + ",".join(map(str, action.choices)) + "}"
    else:
        metavar = action.dest.upper() if action.option_strings else action.dest
    suffix = {"?": f"[{metavar}]", "*": f"[{metavar} ...]", "+": f"{metavar} [...]"}.get(action.nargs, metavar)
    return f"`{suffix}`".replace("|", "\\|")


def _parser_section(parser: argparse.ArgumentParser, title: str, level: int, summary: str = "") -> list[str]:
    lines = [f"{'#' * level} `{title}`", ""]
    description = " ".join((parser.description or summary or "").split())
    if description:
        lines += [description, ""]
    subcommands = []
    for group in parser._action_groups:
        actions = [a for a in group._group_actions if not isinstance(a, argparse._HelpAction)]
        rows = []
        for action in actions:
            if isinstance(action, argparse._SubParsersAction):
                subcommands.append(action)
                continue
            name = ", ".join(f"`{o}`" for o in action.option_strings) or f"`{action.dest}`"
            rows.append(f"| {name} | {_argument(action)} | {_default(action)} | {_help(action, title)} |")
        if rows:
            heading = group.title if group.title not in ("options", "optional arguments") else "options"
            lines += [f"*{heading}*", "", "| option | argument | default | what |", "|---|---|---|---|", *rows, ""]
    if parser.epilog:
        if parser.formatter_class is argparse.RawDescriptionHelpFormatter:
            lines += ["```", parser.epilog.strip("\n"), "```", ""]
        else:
            lines += [" ".join(parser.epilog.split()), ""]
    for action in subcommands:
        helps = {choice.dest: choice.help or "" for choice in action._choices_actions}
        lines += ["Subcommands: " + ", ".join(f"`{name}`" for name in action.choices) + ".", ""]
        for name, sub in action.choices.items():
            lines += _parser_section(sub, f"{title} {name}", min(level + 1, 6), helps.get(name, ""))
    return lines


def reference() -> str:
    lines = ["# Command-line reference", "",
             "<!-- generated by python docs/cli_reference.py: do not edit; "
             "tests/test_docs.py checks it is current -->", "",
             "Every option of every installed command, read from its argparse parser "
             "(`COMMAND --help` prints the same). Usage and examples: [usage.md](usage.md).", ""]
    commands = entry_points()
    lines += ["Commands: " + ", ".join(f"[`{name}`](#{name})" for name in commands) + ".", ""]
    for name, target in commands.items():
        for parser in parsers_of(target):
            title = parser.prog if parser.prog.startswith(name) else name
            lines += _parser_section(parser, title, 2 if title == name else 3)
    return "\n".join(lines).rstrip("\n") + "\n"


def main() -> int:
    return write_or_check(__doc__.split("\n\n")[0], DOC, reference, "the commands' parsers")


if __name__ == "__main__":
    sys.exit(main())
