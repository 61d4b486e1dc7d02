"""The `identify` command's help: its formatter and each subcommand's example."""

from __future__ import annotations

import argparse

__all__ = [
    "EXAMPLES",
    "HelpFormatter",
]


class HelpFormatter(argparse.HelpFormatter):
    """argparse's help, except that an indented line of a description or epilog is kept as written.

    An example command stays one line that can be copied, where argparse would fill it
    into the paragraph around it.
    """

    def _fill_text(self, text, width, indent):
        out: list[str] = []
        para: list[str] = []

        def flush():
            if para:
                out.append(super(HelpFormatter, self)._fill_text(" ".join(para), width, indent))
                para.clear()

        for line in text.splitlines():
            if line.strip() and not line.startswith(" "):
                para.append(line)
                continue
            flush()
            out.append(indent + line if line.strip() else "")  # a blank line: a new paragraph
        flush()
        return "\n".join(out)


#: each subcommand's example, the last lines of its --help
EXAMPLES = {
    "fit": "example (three shipped quasi-steady stand-ins, the README's fit):\n"
    "  identify fit data/qs_070um_075rpm.csv data/qs_070um_183rpm.csv data/qs_070um_300rpm.csv "
    "--json result.json --plot fit.png",
    "synth": "example (one quasi-steady stand-in at 0.07 mm and 183 rpm, into a new folder):\n"
    "  identify synth --quasi-steady --clearance-mm 0.07 --rpm 183 --out stand_ins",
    "design": "example (which of 2 clearances x 16 speeds to record next, at the stand-ins' K and mu):\n"
    "  identify design --K 2e9 --mu 7.83e7 --clearance-mm 0.07,0.13 --rpm 75:429:16 --best 3",
    "inspect": "example (what the reader understood of a shipped record):\n"
    "  identify inspect data/qs_070um_075rpm.csv --plot raw.png",
}
