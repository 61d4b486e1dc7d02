"""How a text table is written: its delimiter, decimal mark, header line and units line.

A logger's CSV is seldom ours: a German-locale export writes ``;`` between fields and a
decimal comma (``0,0123``), lines of metadata (device, date, operator) above the header,
and often a line of units under it; a TSV separates by tabs. The dialect is found from
the file: the **header** is the first of the leading lines whose cells, split at a
candidate delimiter (``,``, ``;``, tab), hold the most of the column names the reader
looks for (our ``t_s``, ``theta1_rad``, ... or the names a sidecar's ``channels`` block
gives), and that delimiter is the file's; the line under it is a **units line** when none
of its cells is a number; the **decimal mark** is ``,`` when the delimiter is not a comma
and the numbers of the first rows are written with commas more often than with points. A
sidecar's ``csv`` block states any of them instead (docs/conventions.md):
``{"delimiter": ";", "decimal": ",", "header_row": 4, "units_row": true}``.

The rows themselves are parsed by Python's `csv` module with the dialect found; a cell
with a decimal comma is read as the same number with a point.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass

__all__ = [
    "CSV_KEYS",
    "DELIMITERS",
    "Dialect",
    "find_dialect",
]

#: the delimiters tried, in this order where they tie
DELIMITERS = (",", ";", "\t")
#: leading lines searched for the header (metadata above it)
MAX_PREAMBLE = 100
#: data rows sampled to find the decimal mark
DECIMAL_SAMPLE = 50
#: the sidecar's csv block: key -> what it holds
CSV_KEYS = {
    "delimiter": "one character between fields (',', ';', a tab '\\t', ...)",
    "decimal": "the decimal mark, '.' or ','",
    "header_row": "the file line of the header (1 = the first line)",
    "units_row": "true: the line under the header holds units, not numbers",
}
_COMMA_NUMBER = re.compile(r"^[+-]?\d*,\d+(?:[eE][+-]?\d+)?$")
_POINT_NUMBER = re.compile(r"^[+-]?\d*\.\d+(?:[eE][+-]?\d+)?$")


@dataclass(frozen=True)
class Dialect:
    """How one text table is written.

    Attributes:
        delimiter: the character between fields.
        decimal: the decimal mark of its numbers ("." or ",").
        header_row: the file line of the header (1 = the first; lines above it are
            skipped as metadata).
        units_row: whether the first line under the header holds units (skipped as
            data; a rig file's reader takes a column's unit from it).
        stated: the sidecar's ``csv`` keys this dialect took instead of finding them.
    """

    delimiter: str = ","
    decimal: str = "."
    header_row: int = 1
    units_row: bool = False
    stated: tuple[str, ...] = ()

    def number(self, cell: str) -> float:
        """The number a cell writes (a decimal comma read as a point).

        Raises:
            ValueError: the cell is not a number.
        """
        text = cell.strip()
        if self.decimal == ",":
            text = text.replace(",", ".")
        return float(text)

    def words(self) -> str:
        """The dialect in words, as `identify inspect` prints it."""
        sep = "tab" if self.delimiter == "\t" else repr(self.delimiter)
        out = f"{sep}-separated, decimal {self.decimal!r}, header on line {self.header_row}"
        if self.header_row > 1:
            out += f" ({self.header_row - 1} line{'s' if self.header_row > 2 else ''} above it skipped)"
        if self.units_row:
            out += ", a units line under it"
        if self.stated:
            out += f" (sidecar csv: {', '.join(self.stated)})"
        return out

    def to_dict(self) -> dict:
        """The dialect, JSON-ready."""
        return {
            "delimiter": self.delimiter,
            "decimal": self.decimal,
            "header_row": self.header_row,
            "units_row": self.units_row,
            "stated": list(self.stated),
            "words": self.words(),
        }


def _cells(line: str, delimiter: str) -> list[str]:
    return [c.strip() for c in next(csv.reader([line], delimiter=delimiter), [])]


def _is_number(cell: str, decimal: str) -> bool:
    try:
        Dialect(decimal=decimal).number(cell)
    except ValueError:
        return False
    return True


def find_dialect(lines: list[str], names, *, default: str = ",", stated: dict | None = None) -> Dialect:
    """The dialect of a text table's lines (module docstring).

    Args:
        lines: the file's lines.
        names: the column names the reader looks for (at least two of them on one line
            make it the header).
        default: the delimiter where no header is found (",", or a tab for a TSV): the
            file is then read as before, its first line the header, and the reader's
            own message says what is missing.
        stated: the sidecar's ``csv`` keys (checked by ``_format.stated_dialect``),
            taken as given.

    Returns:
        Dialect.
    """
    stated = stated or {}
    names = set(names)
    tried = [stated["delimiter"]] if "delimiter" in stated else list(dict.fromkeys((default, *DELIMITERS)))
    if "header_row" in stated:
        row = stated["header_row"]
        line = lines[row - 1] if row <= len(lines) else ""
        delimiter = max(tried, key=lambda d: (len(names & set(_cells(line, d))), len(_cells(line, d))))
    else:
        found, delimiter, row = 0, default, 1
        for i, line in enumerate(lines[:MAX_PREAMBLE]):
            for d in tried:  # the first line with the most names; a tie keeps the earlier
                n = len(names & set(_cells(line, d)))
                if n > found:
                    found, delimiter, row = n, d, i + 1
        if found < min(2, len(names)):
            delimiter, row = stated.get("delimiter", default), 1
    following = [ln for ln in lines[row:] if ln.strip()]
    if "decimal" in stated:
        decimal = stated["decimal"]
    elif delimiter == ",":
        decimal = "."
    else:
        sample = [c for ln in following[: DECIMAL_SAMPLE + 1] for c in _cells(ln, delimiter)]
        commas = sum(bool(_COMMA_NUMBER.match(c)) for c in sample)
        points = sum(bool(_POINT_NUMBER.match(c)) for c in sample)
        decimal = "," if commas > points else "."
    if "units_row" in stated:
        units_row = stated["units_row"]
    else:
        under = _cells(following[0], delimiter) if following else []
        units_row = any(under) and not any(_is_number(c, decimal) for c in under if c)
    return Dialect(delimiter, decimal, row, bool(units_row), tuple(k for k in CSV_KEYS if k in stated))
