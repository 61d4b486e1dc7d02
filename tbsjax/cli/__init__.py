"""The `tbsjax` command line: one module per command."""

from ._main import COMMANDS as COMMANDS
from ._main import add_version as add_version
from ._main import build_parser as build_parser
from ._main import main as main
from ._main import run_cli as run_cli

__all__ = ["COMMANDS", "add_version", "build_parser", "main", "run_cli"]
