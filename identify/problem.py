"""The one record-model protocol, and a fit problem as a stack of record models.

A :class:`RecordModel` is the model of one prepared record in the fit coordinates z
(:mod:`identify.coords`): its weighted residuals r = (measured − model)/σ and their
Jacobian ∂r/∂z, its prediction of the channels (for the plot), which rows of r carry
weight, and which method it is and why. Three kinds implement it: the run-up from a
known start (:mod:`identify.runup`), the periodic orbit of a quasi-steady record
(:mod:`identify.steady`) and the statistics of the cycles of one that does not repeat
(:mod:`identify.statistics`). A :class:`Problem` stacks any of them for one (K, μ);
the optimizers (:mod:`identify.optimize`) see only its ``residuals`` and ``evaluate``.
"""

from __future__ import annotations

import abc
import copy
import functools
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from tbsjax import InputError

from .prepare import ESTIMATED, SIDECAR, PreparedRecord

__all__ = ["METHODS", "THREADS", "Problem", "RecordModel", "map_records"]

#: the record models, by their ``method``
METHODS = ("runup", "periodic", "statistics")


class RecordModel(abc.ABC):
    """The model of one record (abstract; the three kinds are final subclasses).

    Attributes:
        record: the prepared record.
        method: one of METHODS.
        reason: why this record got this method (printed with the fit).
    """

    record: PreparedRecord
    method: str
    reason: str

    @abc.abstractmethod
    def residuals(self, z, window_s: float | None = None) -> np.ndarray:
        """(R,) weighted residuals at z (NaN where the model has no value there).

        Args:
            z: (2,) fit coordinates.
            window_s: fit only the samples with t ≤ window_s (run-ups; None: all).
        """

    @abc.abstractmethod
    def residuals_and_jacobian(self, z, window_s: float | None = None, exact: bool = False):
        """(r (R,), J (R, 2)) at z. exact: converge any iterated part of J (the optimum's
        covariance) instead of the cheaper pass an optimizer step needs."""

    @abc.abstractmethod
    def used(self) -> np.ndarray:
        """(R,) bool: the rows of r that carry weight over the whole record."""

    @abc.abstractmethod
    def prediction(self, z) -> np.ndarray | None:
        """(3, N) model channels at the record's samples (NaN where not fitted), or None
        for a model without a pointwise prediction (cycle statistics)."""

    def info(self) -> dict:
        """{"record", "method", "reason", ...}: what the fit reports about this model."""
        return {"record": self.record.label, "method": self.method, "reason": self.reason}


def check_whole(window_s, method: str) -> None:
    """Refuse a window for a model that fits whole records."""
    if window_s is not None:
        raise InputError(f"window_s: the {method} model fits whole records, got window_s = {window_s!r}")


#: records of one problem evaluated at once, on threads (None: one per CPU core)
THREADS: int | None = None


@functools.cache
def _executor(workers: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=workers, thread_name_prefix="identify-record")


def map_records(fn, items, threads: int | None = None) -> list:
    """[fn(item) for item in items], the items on threads at once (a compiled solve
    releases the GIL while it runs, so each record gets a core). Each record model
    keeps its own state and compiled calls, so the results are those of the loop.

    Args:
        fn: called once per item.
        items: the records' models (or anything fn takes).
        threads: at most this many at once (None: THREADS, else the CPU cores; 1: the
            plain loop in this thread).
    """
    items = list(items)
    n = threads or THREADS or os.cpu_count() or 1
    n = min(n, len(items))
    if n <= 1:
        return [fn(x) for x in items]
    return list(_executor(n).map(fn, items))


class Problem:
    """A joint fit of one (K, μ) to several records: their models' residuals stacked.

    Attributes:
        models: the record models, one per record.
        evaluations: {"residuals": n, "jacobian": n} evaluations over all records.
        threads: records evaluated at once (None: one per CPU core; 1: one at a time).
    """

    def __init__(self, models: list[RecordModel], threads: int | None = None):
        if not models:
            raise InputError("traces: need at least one record to fit")
        self.models = list(models)
        self.evaluations = {"residuals": 0, "jacobian": 0}
        self.threads = threads

    @property
    def records(self) -> list[PreparedRecord]:
        return [m.record for m in self.models]

    @property
    def noise_source(self) -> str:
        """SIDECAR when every record states its noise, else ESTIMATED."""
        return ESTIMATED if any(r.noise_source != SIDECAR for r in self.records) else SIDECAR

    def residuals(self, z, window_s: float | None = None) -> np.ndarray:
        """Stacked weighted residuals (R,), no Jacobian."""
        self.evaluations["residuals"] += 1
        return np.concatenate(map_records(lambda m: m.residuals(z, window_s), self.models, self.threads))

    def evaluate(self, z, window_s: float | None = None, exact: bool = False):
        """Stacked weighted residuals (R,) and Jacobian (R, 2)."""
        self.evaluations["jacobian"] += 1
        rs, Js = zip(
            *map_records(lambda m: m.residuals_and_jacobian(z, window_s, exact), self.models, self.threads)
        )
        return np.concatenate(rs), np.concatenate(Js)

    def used(self) -> np.ndarray:
        """(R,) bool: the stacked rows that carry weight."""
        return np.concatenate([m.used() for m in self.models])

    def blocks(self) -> list[tuple[int, int]]:
        """(start, stop) of each model's rows in the stacked residuals."""
        out, k = [], 0
        for m in self.models:
            n = m.used().size
            out.append((k, k + n))
            k += n
        return out

    def predictions(self, z) -> list[np.ndarray | None]:
        """Each model's prediction at z (see RecordModel.prediction)."""
        return map_records(lambda m: m.prediction(z), self.models, self.threads)

    def methods(self) -> list[dict]:
        """Each model's info: which method and why."""
        return [m.info() for m in self.models]

    def subset(self, idx) -> Problem:
        """A view on some records (the same model objects, shared counts)."""
        sub = copy.copy(self)
        sub.models = [self.models[k] for k in idx]
        return sub
