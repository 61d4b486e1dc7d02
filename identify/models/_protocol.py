"""The one record-model protocol, and a fit problem as a stack of record models.

A [`RecordModel`][identify.RecordModel] is the model of one prepared record in the fit coordinates z
(`identify.coords`): its weighted residuals r = (measured − model)/σ and their
Jacobian ∂r/∂z, its prediction of the channels (for the plot), which rows of r carry
weight, and which method it is and why. Three kinds implement it: the run-up from a
known start (`identify.models`), the periodic orbit of a quasi-steady record
(`identify.models`) and the statistics of the cycles of one that does not repeat
(`identify.models`). A [`Problem`][identify.Problem] stacks any of them for one (K, μ);
the optimizers (`identify.fitting`) see only its ``residuals`` and ``evaluate``.
"""

from __future__ import annotations

import abc
import copy
import functools
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from tbsjax import InputError

from .. import coords as C
from ..records import ESTIMATED, SIDECAR, PreparedRecord
from ._free import local_name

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
    #: per-record parameters it fits beside (z_K, z_D) (identify.models; its z is
    #: (z_K, z_D, u_1 … u_L) in this order)
    local: tuple[str, ...] = ()

    def local_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) fit coordinates of its per-record parameters."""
        return np.zeros(0), np.zeros(0)

    def local_values(self, z) -> dict:
        """{name: SI value} of its per-record parameters at z.

        Args:
            z: (2 + len(local),) the record's fit coordinates (z_K, z_D, u_1 … u_L).

        Returns:
            dict: {per-record parameter name: its SI value} (empty without ``local``).
        """
        return {}

    @abc.abstractmethod
    def residuals(self, z, window_s: float | None = None) -> np.ndarray:
        """(R,) weighted residuals at z (NaN where the model has no value there).

        Args:
            z: (2 + len(local),) the record's fit coordinates.
            window_s: fit only the samples with t ≤ window_s, s (run-ups; None: all).

        Returns:
            np.ndarray: (R,) weighted residuals weight·(measured − model)/σ.
        """

    @abc.abstractmethod
    def residuals_and_jacobian(self, z, window_s: float | None = None, exact: bool = False):
        """(r (R,), J (R, len(z))) at z.

        Args:
            z: (2 + len(local),) the record's fit coordinates.
            window_s: fit only the samples with t ≤ window_s, s (run-ups; None: all).
            exact: converge any iterated part of J (the optimum's covariance) instead of
                the cheaper pass an optimizer step needs.

        Returns:
            tuple: r (R,) the weighted residuals and J (R, len(z)) their Jacobian ∂r/∂z.
        """

    @abc.abstractmethod
    def used(self) -> np.ndarray:
        """(R,) bool: the rows of r that carry weight over the whole record."""

    @abc.abstractmethod
    def prediction(self, z) -> np.ndarray | None:
        """(3, N) model channels at the record's samples, or None.

        Args:
            z: (2 + len(local),) the record's fit coordinates.

        Returns:
            np.ndarray | None: (3, N) the model's α, ÿ3 and M_d (SI) at the record's samples
            (NaN where not fitted), or None for a model without a pointwise prediction
            (cycle statistics).
        """

    def tightened(self, factor: float) -> RecordModel | None:
        """The same record model with its solver's tolerances `factor` × tighter, or None.

        The error budget's re-solve. None for a model whose answer does not converge with
        the solver (cycle statistics: its averages move with any change of the solver by
        their sampling spread, not by the solver's error).

        Args:
            factor: the tolerance factor (< 1: tighter).

        Returns:
            A new record model (warm-started from this one's state), or None.
        """
        return None

    @property
    def solver_rtol(self) -> float:
        """The relative tolerance of the solver its residuals come from (NaN: none)."""
        return float("nan")

    def info(self) -> dict:
        """{"record", "method", "reason", ...}: what the fit reports about this model."""
        return {"record": self.record.label, "method": self.method, "reason": self.reason}


def check_whole(window_s, method: str) -> None:
    """Refuse a window for a model that fits whole records."""
    if window_s is not None:
        raise InputError(f"window_s: the {method} model fits whole records, got window_s = {window_s!r}")


#: records of one problem evaluated at once, on threads (None: one per CPU core)
THREADS: int | None = None
#: the tolerance factor of the accurate re-solve (the fit's polish after LM and the error
#: budget's check, identify.analysis): the check solve's tolerances over the fit's
TIGHTER = 0.1
#: a fit whose residuals exceed the stated noise this much does not reproduce the traces
#: (identify.analysis withholds its intervals; the fit does not polish it)
MAX_CHI2_REDUCED = 2.0


@functools.cache
def _executor(workers: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=workers, thread_name_prefix="identify-record")


def map_records(fn, items, threads: int | None = None) -> list:
    """[fn(item) for item in items], the items on threads at once.

    A compiled solve releases the GIL while it runs, so each record gets a core. Each
    record model keeps its own state and compiled calls, so the results are those of the
    loop.

    Args:
        fn: called once per item.
        items: the records' models (or anything fn takes).
        threads: at most this many at once (None: THREADS, else the CPU cores; 1: the
            plain loop in this thread).

    Returns:
        list: fn(item) per item, in the items' order.
    """
    items = list(items)
    n = threads or THREADS or os.cpu_count() or 1
    n = min(n, len(items))
    if n <= 1:
        return [fn(x) for x in items]
    return list(_executor(n).map(fn, items))


class Problem:
    """A joint fit of one (K, μ) to several records: their models' residuals stacked.

    Its coordinates θ are (z_K, z_D) followed by each record's per-record parameters
    (``RecordModel.local``) in record order; a (z_K, z_D) alone stands for them all at
    their stated values. Record k sees ``model_z(k, θ)``.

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
        #: per record, whether `tightened` gave it a tighter model (True in a problem of
        #: the models themselves)
        self.tight_records = [True] * len(self.models)
        self._tightened: dict[float, Problem | None] = {}
        self._exact: tuple[np.ndarray, list] | None = None

    @property
    def records(self) -> list[PreparedRecord]:
        return [m.record for m in self.models]

    @property
    def noise_source(self) -> str:
        """SIDECAR when every record states its noise, else ESTIMATED."""
        return ESTIMATED if any(r.noise_source != SIDECAR for r in self.records) else SIDECAR

    # the coordinates ---------------------------------------------------------------------
    def columns(self) -> list[np.ndarray]:
        """Per record, the indices into θ of its model's z."""
        out, k = [], 2
        for m in self.models:
            n = len(m.local)
            out.append(np.concatenate([[0, 1], np.arange(k, k + n)]).astype(int))
            k += n
        return out

    @property
    def n_params(self) -> int:
        return 2 + sum(len(m.local) for m in self.models)

    def names(self) -> list[str]:
        """θ's names: "K", "mu", then "name@record stem" per record."""
        return ["K", "mu"] + [local_name(n, m.record.trace.path) for m in self.models for n in m.local]

    def extend(self, z) -> np.ndarray:
        """θ of a (z_K, z_D) (per-record parameters at their stated values), or θ itself.

        Args:
            z: (2,) (z_K, z_D), or a full θ (n_params,).

        Returns:
            np.ndarray: (n_params,) θ.
        """
        z = np.asarray(z, float)
        return np.concatenate([z, np.zeros(self.n_params - 2)]) if z.size == 2 else z

    def model_z(self, k: int, theta) -> np.ndarray:
        """Record k's z from θ.

        Args:
            k: the record's index in ``models``.
            theta: (n_params,) θ, or (2,) (z_K, z_D) alone.

        Returns:
            np.ndarray: (2 + L,) record k's z: (z_K, z_D) and its L per-record parameters.
        """
        return self.extend(theta)[self.columns()[k]]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of θ: identify.coords' box, then each record's own."""
        parts = [m.local_bounds() for m in self.models]
        lo = np.concatenate([C.Z_LOWER, *[p[0] for p in parts]])
        hi = np.concatenate([C.Z_UPPER, *[p[1] for p in parts]])
        return lo, hi

    def local_values(self, theta) -> dict:
        """{"name@record stem": SI value} of the per-record parameters at θ.

        Args:
            theta: (n_params,) θ, or (2,) (z_K, z_D) alone.

        Returns:
            dict: {"name@record stem": SI value} over every record's per-record parameters.
        """
        out = {}
        for k, m in enumerate(self.models):
            for n, v in m.local_values(self.model_z(k, theta)).items():
                out[local_name(n, m.record.trace.path)] = v
        return out

    # evaluations -----------------------------------------------------------------------------
    def residuals(self, z, window_s: float | None = None) -> np.ndarray:
        """Stacked weighted residuals (R,), no Jacobian.

        Args:
            z: (n_params,) θ, or (2,) (z_K, z_D) alone.
            window_s: fit only the samples with t ≤ window_s, s (run-ups; None: all).

        Returns:
            np.ndarray: (R,) every record's weighted residuals, in record order.
        """
        self.evaluations["residuals"] += 1
        items = list(enumerate(self.models))
        return np.concatenate(
            map_records(lambda km: km[1].residuals(self.model_z(km[0], z), window_s), items, self.threads)
        )

    def evaluate(self, z, window_s: float | None = None, exact: bool = False):
        """Stacked weighted residuals (R,) and Jacobian (R, n_params).

        Args:
            z: (n_params,) θ, or (2,) (z_K, z_D) alone.
            window_s: fit only the samples with t ≤ window_s, s (run-ups; None: all).
            exact: converge any iterated part of J (the optimum's covariance).

        Returns:
            tuple: r (R,) and J (R, n_params) = ∂r/∂θ, in record order.
        """
        self.evaluations["jacobian"] += 1
        items = list(enumerate(self.models))
        rs, Js = zip(
            *map_records(
                lambda km: km[1].residuals_and_jacobian(self.model_z(km[0], z), window_s, exact),
                items,
                self.threads,
            )
        )
        if exact and window_s is None:
            self._exact = (np.array(z, float), [(np.asarray(r), np.asarray(J)) for r, J in zip(rs, Js)])
        P = self.n_params
        if P == 2:
            return np.concatenate(rs), np.concatenate(Js)
        full = []
        for cols, J in zip(self.columns(), Js):
            Jk = np.zeros((J.shape[0], P))
            Jk[:, cols] = J
            full.append(Jk)
        return np.concatenate(rs), np.concatenate(full)

    def exact_parts(self, z) -> list | None:
        """Each record's (r, J) of the last exact whole-record `evaluate`, if it was at z.

        Args:
            z: θ (as passed to `evaluate`).

        Returns:
            list: per record, (r (R_k,), J (R_k, 2 + L_k)) as its model returned them, or
            None when the last exact evaluation was elsewhere (or there was none).
        """
        if self._exact is None or not np.array_equal(self._exact[0], np.asarray(z, float)):
            return None
        return self._exact[1]

    def residuals_at(self, z) -> np.ndarray:
        """(R,) the stacked residuals at z, read from the last exact evaluation when it was there.

        For a problem whose masks no longer change (a finished fit): the exact
        evaluation's residuals are the residuals, so reading them saves a solve.

        Args:
            z: θ.

        Returns:
            np.ndarray: (R,) every record's weighted residuals, in record order.
        """
        parts = self.exact_parts(z)
        return np.concatenate([r for r, _ in parts]) if parts is not None else self.residuals(z)

    def tightened(self, factor: float) -> Problem | None:
        """The records on solvers `factor` × tighter, warm-started from these models' orbits.

        Made once per factor and kept, so its orbits stay warm from one call to the next
        (the fit's polish and the error budget's re-solve share it, and the budget reads
        the polish's last exact evaluation through `exact_parts`). A record without a
        tighter model (cycle statistics: `RecordModel.tightened` None) keeps its own;
        ``tight_records`` says which were tightened.

        Args:
            factor: the tolerance factor (< 1: tighter).

        Returns:
            Problem, or None when no record has a tighter model.
        """
        if factor not in self._tightened:
            tight = [m.tightened(factor) for m in self.models]
            out = None
            if any(t is not None for t in tight):
                out = Problem([m if t is None else t for t, m in zip(tight, self.models)], self.threads)
                out.tight_records = [t is not None for t in tight]
                out.evaluations = self.evaluations  # one count of what the fit cost
            self._tightened[factor] = out
        return self._tightened[factor]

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
        """Each model's prediction at z (see RecordModel.prediction).

        Args:
            z: (n_params,) θ, or (2,) (z_K, z_D) alone.

        Returns:
            list: per record, (3, N) model channels or None.
        """
        items = list(enumerate(self.models))
        return map_records(lambda km: km[1].prediction(self.model_z(km[0], z)), items, self.threads)

    def methods(self) -> list[dict]:
        """Each model's info: which method and why."""
        return [m.info() for m in self.models]

    def subset(self, idx) -> Problem:
        """A view on some records (the same model objects, shared counts).

        Args:
            idx: indices into ``models`` of the records to keep, in that order.

        Returns:
            Problem: the problem of those records.
        """
        sub = copy.copy(self)
        sub.models = [self.models[k] for k in idx]
        sub.tight_records = [self.tight_records[k] for k in idx]
        sub._tightened, sub._exact = {}, None
        return sub
