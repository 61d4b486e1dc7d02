"""Sweep progress on stderr.

A tqdm bar on a terminal (members done, rate, ETA), one plain line per finished chunk
otherwise (logs, CI, a batch job's output file).
"""

from __future__ import annotations

import sys
import time


class Progress:
    """A sweep's progress report.

    progress: True (stderr), a file object, or False/None (silent).
    total members; `initial` of them already done (a resumed store).
    """

    def __init__(self, progress, *, total: int, chunks: int, initial: int = 0, initial_chunks: int = 0):
        self.file = None if not progress else (sys.stderr if progress is True else progress)
        self.total, self.chunks = int(total), int(chunks)
        self.done, self.done_chunks = int(initial), int(initial_chunks)
        self._start_done = self.done
        self._t0 = time.perf_counter()
        self.bar = None
        if self.file is not None and getattr(self.file, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(
                total=self.total,
                initial=self.done,
                unit="member",
                desc="sweep",
                file=self.file,
                dynamic_ncols=True,
                smoothing=0.3,
            )
        elif self.file is not None and initial:
            print(
                f"sweep: resumed {self.done}/{self.total} members "
                f"({self.done_chunks}/{self.chunks} chunks) from the store",
                file=self.file,
                flush=True,
            )

    def update(self, members: int) -> None:
        """A chunk of `members` real members finished."""
        self.done += members
        self.done_chunks += 1
        if self.bar is not None:
            self.bar.update(members)
        elif self.file is not None:
            elapsed = time.perf_counter() - self._t0
            rate = (self.done - self._start_done) / elapsed if elapsed > 0 else float("nan")
            left = self.total - self.done
            eta = left / rate if rate > 0 else float("nan")
            print(
                f"sweep: chunk {self.done_chunks}/{self.chunks} ({self.done}/{self.total} members) "
                f"{elapsed:.1f} s, {rate:.2f} members/s, ETA {eta:.0f} s",
                file=self.file,
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
