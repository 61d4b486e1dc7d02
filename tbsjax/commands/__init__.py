"""Subcommands of the `tbsjax` command line (one module each)."""
