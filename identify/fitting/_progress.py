"""The fit's progress on a stream: a redrawn bar on a terminal, one line per stage elsewhere."""

from __future__ import annotations

import math
import sys

__all__ = ["TextProgress", "end_stage", "text_progress"]


class TextProgress:
    """The fit's progress on a stream.

    On a terminal a one-line bar with the loss, redrawn in place; elsewhere (a log file,
    CI, a batch job's output) one plain line per stage, written when the stage ends, so a
    file holds no redrawn bars.

    Called as ``progress(tag, it, total, loss, K, mu)`` after each iteration of a stage;
    `end_stage` closes the stage.

    Args:
        stream: a text stream (None: stderr); a bar is redrawn only where its
            ``isatty()`` is true.
        width: the bar's width in characters.
    """

    def __init__(self, stream=None, width: int = 24):
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._line: str | None = None

    def __call__(self, tag, it, total, c, K, mu):
        n = int(self.width * it / max(total, 1))
        tail = "" if math.isnan(c) else f" loss {c:12.6g}  K {K:9.3e}  mu {mu:9.3e}"
        self._line = f"{tag:<22} [{'#' * n}{'.' * (self.width - n)}] {it:>3}/{total}{tail}"
        if self.tty:
            self.stream.write("\r" + self._line)
            self.stream.flush()

    def end(self) -> None:
        """The stage is over: a new line on a terminal, the stage's last line elsewhere."""
        if self._line is not None:
            self.stream.write("\n" if self.tty else self._line + "\n")
            self.stream.flush()
        self._line = None


def text_progress(stream=None, width=24) -> TextProgress:
    """The fit's progress on `stream` (default stderr): see `TextProgress`.

    Args:
        stream: a text stream (None: stderr).
        width: the bar's width in characters.

    Returns:
        TextProgress: the progress callback.
    """
    return TextProgress(stream, width)


def end_stage(progress) -> None:
    """Close a stage of `progress`.

    Args:
        progress: a `TextProgress`, or any other callback or None: one without an
            ``end()`` has no stages and is left alone.
    """
    end = getattr(progress, "end", None)
    if callable(end):
        end()
