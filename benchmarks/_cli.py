"""The benchmarks' one command-line shape: a script of subcommands, each described by its
own text (its first line the one-line help)."""

from __future__ import annotations

import argparse


def subcommands(description: str):
    """The parser of a script and a function adding one subcommand.

    Args:
        description: the script's text (its docstring).

    Returns:
        (parser, add): ``add(name, text)`` adds the subcommand and returns its parser.
    """
    raw = argparse.RawDescriptionHelpFormatter
    ap = argparse.ArgumentParser(description=description, formatter_class=raw)
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="SUBCOMMAND")

    def add(name: str, text: str):
        # a % in a help text would be read as a format directive
        return sub.add_parser(
            name, help=text.splitlines()[0].replace("%", "%%"), description=text, formatter_class=raw
        )

    return ap, add
