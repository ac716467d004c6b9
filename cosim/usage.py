"""The README's command-line usage, rendered from :func:`cosim.cli.parser`.

``python -m cosim.usage`` prints it; ``python -m cosim.usage --write`` puts it into README.md,
in the code block that follows :data:`MARKER`. Each command is a synopsis (its arguments and
options in the parser's order) and its help, with the shipped systems and sweep specs for the
``SYSTEM`` and ``SPEC`` arguments.
"""
import argparse
import textwrap
from pathlib import Path

from cosim.cli import parser
from cosim.studies.sweep import SWEEP_DIR
from cosim.systems import descriptions

README = Path(__file__).resolve().parents[1] / "README.md"
MARKER = "<!-- python -m cosim.usage --write -->"
WIDTH = 92      # the README's code blocks
COLUMN = 36     # where a command's help starts


def sweep_specs():
    """Names of the shipped sweep specs (``cosim/sweeps/NAME.toml``)."""
    return sorted(p.stem for p in SWEEP_DIR.glob("*.toml"))


def shipped():
    """``{positional dest: names}`` of the arguments whose shipped names the usage lists."""
    return {"system": descriptions.available(), "spec": sweep_specs()}


# argparse's actions are read through its classes and lists (_actions, _choices_actions):
# the parser has no public view of them.
def _token(action):
    """One argument of a synopsis: ``SCENARIO``, ``[--fmi 2|3]``, ``[--set NAME=VALUE ...]``."""
    if not action.option_strings:
        return action.metavar or action.dest.upper()
    flag = max(action.option_strings, key=len)
    if action.nargs != 0:
        value = ("|".join(map(str, action.choices)) if action.choices
                 else action.metavar or action.dest.upper())
        flag += f" {value}" + (" ..." if isinstance(action, argparse._AppendAction) else "")
    return flag if action.required else f"[{flag}]"


def _synopsis(name, sub):
    """The synopsis lines of command ``name`` (its subparser ``sub``), wrapped at WIDTH."""
    actions = [a for a in sub._actions if not isinstance(a, argparse._HelpAction)]
    ordered = [a for a in actions if not a.option_strings] + [a for a in actions
                                                             if a.option_strings]
    head = f"idapbc {name}"
    lines = [head]
    for token in map(_token, ordered):
        if len(lines[-1]) + 1 + len(token) > WIDTH:
            lines.append(" " * len(head))
        lines[-1] += " " + token
    return lines


def _help(text, sub, names):
    """The help of a command and the shipped names of its positional arguments."""
    for action in sub._actions:
        if not action.option_strings and action.dest in names:
            text += (f"; {action.dest.upper()}: {', '.join(names[action.dest])} or a .toml "
                     "path")
    return text


def _commands():
    """``(name, subparser, help)`` of every command, in the parser's order."""
    subparsers = next(a for a in parser()._actions
                      if isinstance(a, argparse._SubParsersAction))
    helps = {a.dest: a.help for a in subparsers._choices_actions}
    return [(name, sub, helps[name]) for name, sub in subparsers.choices.items()]


def render():
    """The usage block: every command's synopsis and help (no fences)."""
    names = shipped()
    out = []
    for name, sub, text in _commands():
        lines = _synopsis(name, sub)
        helps = textwrap.wrap(_help(text, sub, names), WIDTH - COLUMN,
                              break_on_hyphens=False)
        if len(lines[-1]) + 2 <= COLUMN:
            lines[-1] = lines[-1].ljust(COLUMN) + helps.pop(0)
        lines += [" " * COLUMN + h for h in helps]
        out += lines
    return "\n".join(out) + "\n"


def _span(text):
    """Start and end offsets of the usage block's contents in the README's ``text``."""
    at = text.find(MARKER)
    if at < 0:
        raise ValueError(f"README.md has no line {MARKER}")
    start = text.index("```\n", at) + 4
    return start, text.index("```\n", start)


def readme_block(text):
    """The usage block of the README's ``text``."""
    start, end = _span(text)
    return text[start:end]


def write(path=README):
    """Put :func:`render`'s block into the README at ``path``; True if it changed."""
    text = Path(path).read_text()
    start, end = _span(text)
    new = text[:start] + render() + text[end:]
    Path(path).write_text(new)
    return new != text


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m cosim.usage",
                                description=__doc__.split("\n")[0])
    p.add_argument("--write", action="store_true", help=f"update the block in {README.name}")
    if p.parse_args(argv).write:
        print(f"{'wrote' if write() else 'unchanged'} {README}")
    else:
        print(render(), end="")


if __name__ == "__main__":
    main()
