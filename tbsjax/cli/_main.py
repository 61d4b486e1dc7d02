"""The `tbsjax` command line.

Each subcommand lives in ``tbsjax/cli/_<name>.py`` and provides
``add_parser(subparsers)`` and ``run(args) -> int``.

Errors in user input or a failed solve print one line ``tbsjax: error: ...`` to
stderr and exit with status 2 (no traceback).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .._errors import InputError, SimulationError

COMMANDS = ["simulate", "sweep", "report"]
"""The subcommands of ``tbsjax``, each a module ``tbsjax/cli/_<name>.py``."""


def build_parser(commands=COMMANDS) -> argparse.ArgumentParser:
    """The ``tbsjax`` argument parser with one subparser per command.

    Args:
        commands: the subcommands to include.

    Returns:
        argparse.ArgumentParser: each subparser's defaults carry its ``run``.
    """
    parser = argparse.ArgumentParser(
        prog="tbsjax",
        description="Crank–slider with a clearance tripod-ball sliding joint: "
        "simulate, sweep and report (SI units inside; mm and rpm at the edges).",
    )
    add_version(parser)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in commands:
        mod = importlib.import_module(f"tbsjax.cli._{name}")
        p = mod.add_parser(sub)
        p.set_defaults(_run=mod.run)
    return parser


def add_version(parser: argparse.ArgumentParser) -> None:
    """Give a program's parser ``--version`` (the installed tbsjax's version).

    Args:
        parser: the program's top-level parser (``tbsjax``'s or ``identify``'s).
    """
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")


def run_cli(parser: argparse.ArgumentParser, argv=None, prog="tbsjax") -> int:
    """Parse, configure the process and run the chosen subcommand.

    The process is configured with [`tbsjax.configure`][tbsjax.configure] (64-bit mode, compilation
    cache) after parsing, so ``--help`` stays fast.

    Args:
        parser: a parser from [`build_parser`][tbsjax.cli.build_parser] (or identify's).
        argv: the arguments (default ``sys.argv[1:]``).
        prog: the program's name in error lines.

    Returns:
        int: the exit status: the command's, 2 after bad input or a failed solve (one
        line ``prog: error: ...`` on stderr, no traceback), 130 on Ctrl-C.
    """
    args = parser.parse_args(argv)
    from .._config import configure

    configure()
    try:
        return int(args._run(args) or 0)
    except (InputError, SimulationError, FileNotFoundError, IsADirectoryError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


def main(argv=None) -> int:
    """The ``tbsjax`` console script.

    Args:
        argv: the arguments (default ``sys.argv[1:]``).

    Returns:
        int: the exit status ([`run_cli`][tbsjax.cli.run_cli]).
    """
    return run_cli(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
