"""The sidecar's ``channels`` block: which channel of a rig's file is which observable.

``"channels": {"theta1": {"name": "Crank angle", "unit": "deg"}, "alpha": {"name": "Rod
angle", "unit": "mrad"}, "y3_ddot": {"name": "Slider accel", "unit": "standard_gravity"},
"Md": {"name": "Drive torque", "unit": "N*m"}, "t": {"name": "time_ms", "unit": "ms"}}``,
each entry with an optional ``group`` (a TDMS or HDF5 group, an MDF channel group's
index) and a top-level ``group`` for all of them. ``theta1`` and at least one measured
channel are required; ``t`` may be left out where the file carries its own timing (TDMS
waveform properties, MDF's master channel). A ``unit`` left out is the file's own (TDMS
``unit_string``, MDF's channel unit, an HDF5 ``unit``/``units`` attribute, a CSV header's
``[ms]``).

Units are parsed by pint and checked against each observable's dimension: time, angle
(pint's radian and what reduces to it: ``deg``, ``mrad``, ``turn``), acceleration, torque.
To pint ``g`` is the gram, so ``g`` for an acceleration is refused with a message that
names ``standard_gravity``/``g_0``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

from ._format import CHANNELS, REQUIRED, TraceError

__all__ = [
    "OBSERVABLES",
    "RIG_EXTRA",
    "SI_UNITS",
    "Source",
    "channel_map",
    "need",
    "si_factor",
]

#: the observables a channels block maps, in this order everywhere
OBSERVABLES = ("t", "theta1", *CHANNELS)
#: each observable's SI unit as pint writes it (the CSV's suffixes)
SI_UNITS = {"t": "s", "theta1": "rad", "alpha": "rad", "y3_ddot": "m/s^2", "Md": "N*m"}
_KIND = {
    "t": ("a time", "'s', 'ms'"),
    "theta1": ("an angle", "'rad', 'deg', 'turn'"),
    "alpha": ("an angle", "'rad', 'mrad', 'deg'"),
    "y3_ddot": ("an acceleration", "'m/s^2', 'standard_gravity'"),
    "Md": ("a torque", "'N*m', 'mN*m'"),
}
#: what the readers of the rig's files need (pyproject's optional extra)
RIG_EXTRA = 'pip install "tbsjax[rig]"'


def need(module: str, path, what: str):
    """Import a reader's library, or a one-line TraceError naming the extra.

    Args:
        module: the module (``nptdms``, ``asammdf``, ``h5py``, ``scipy.io``, ``pint``).
        path: the record (for the message).
        what: what it is needed for (``reading TDMS files``).

    Returns:
        The module.

    Raises:
        TraceError: it is not installed.
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        top = module.split(".")[0]
        raise TraceError(f"{path}: {what} needs {top}, which is not installed ({RIG_EXTRA})") from None


@dataclass(frozen=True)
class Source:
    """One observable's channel in a rig's file.

    Attributes:
        observable: ``t``, ``theta1``, ``alpha``, ``y3_ddot`` or ``Md``.
        name: the file's channel name (an HDF5 or MATLAB path may have ``/``).
        unit: the unit the sidecar states (None: the file's own).
        group: the group to look in (None: every group).
        required: a channel the file lacks is an error (False: the default map's
            measured channels and time, looked for under our CSV names).
    """

    observable: str
    name: str
    unit: str | None = None
    group: str | None = None
    required: bool = True

    @property
    def key(self) -> str:
        """The sidecar key of this entry (for messages)."""
        return f"channels.{self.observable}"


def channel_map(jpath, side: dict) -> dict[str, Source]:
    """The channels block of a sidecar, checked (units are checked by `si_factor`).

    Without a block, the file's channels are looked for under our CSV names in SI
    (``theta1_rad`` required; ``t_s``, ``alpha_rad``, ``y3_ddot_m_s2``, ``Md_Nm`` if
    present).

    Args:
        jpath: the sidecar (for messages).
        side: the sidecar.

    Returns:
        {observable: Source} in OBSERVABLES order.

    Raises:
        TraceError: a block that is not an object, an unknown observable, an entry
            without a ``name``, a ``unit`` or ``group`` that is not a string, no
            ``theta1`` or no measured channel.
    """
    group = side.get("group")
    if group is not None and not isinstance(group, (str, int)):
        raise TraceError(f"{jpath}: key 'group': must be a string (a group of the file), got {group!r}")
    block = side.get("channels")
    if block is None:
        return {
            o: Source(o, REQUIRED[o], SI_UNITS[o], None if group is None else str(group), o == "theta1")
            for o in OBSERVABLES
        }
    if not isinstance(block, dict):
        raise TraceError(f"{jpath}: key 'channels': must be an object observable -> {{name, unit}}")
    out = {}
    for obs, entry in block.items():
        if obs not in OBSERVABLES:
            raise TraceError(
                f"{jpath}: key 'channels.{obs}': not an observable (one of {', '.join(OBSERVABLES)})"
            )
        if isinstance(entry, str):
            entry = {"name": entry}
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str) or not entry["name"]:
            raise TraceError(
                f"{jpath}: key 'channels.{obs}': must be an object with a 'name' (the file's channel)"
            )
        unknown = sorted(set(entry) - {"name", "unit", "group"})
        if unknown:
            raise TraceError(f"{jpath}: key 'channels.{obs}.{unknown[0]}': unknown key (name, unit, group)")
        for key in ("unit", "group"):
            v = entry.get(key)
            if v is not None and not (isinstance(v, str) or (key == "group" and isinstance(v, int))):
                raise TraceError(f"{jpath}: key 'channels.{obs}.{key}': must be a string, got {v!r}")
        g = entry.get("group", group)
        out[obs] = Source(obs, entry["name"], entry.get("unit"), None if g is None else str(g))
    if "theta1" not in out:
        raise TraceError(f"{jpath}: key 'channels': needs 'theta1' (the crank angle)")
    if not any(c in out for c in CHANNELS):
        raise TraceError(f"{jpath}: key 'channels': needs at least one of {', '.join(CHANNELS)}")
    return {o: out[o] for o in OBSERVABLES if o in out}


@functools.lru_cache(maxsize=1)
def _registry():
    """The default pint registry (built once: it takes a fraction of a second)."""
    import pint

    return pint.UnitRegistry()


@functools.lru_cache(maxsize=256)
def _parse(unit: str):
    """(factor to SI, root units as text, dimensionality as text) of a pint unit."""
    ureg = _registry()
    factor, root = ureg.get_root_units(unit)
    dim = str(ureg.Quantity(1.0, unit).dimensionality)
    return float(factor), str(root), dim


def si_factor(where: str, source: Source, unit: str, path=None) -> float:
    """The factor that takes `source`'s values in `unit` to SI, its dimension checked.

    Args:
        where: what states the unit, for messages (``"<sidecar>: key
            'channels.alpha.unit'"`` or the file's channel).
        source: the channel.
        unit: its unit (pint's syntax: ``deg``, ``mrad``, ``standard_gravity``,
            ``N*m``, ``ms``).
        path: the record (for the message when pint is missing).

    Returns:
        The factor: SI value = factor × value.

    Raises:
        TraceError: pint is missing, the unit is unknown to pint or of another
            dimension than the observable's (``g``, the gram, for an acceleration says
            to write ``standard_gravity``).
    """
    need("pint", path or where.split(":")[0], "reading units of a channels block")
    obs = source.observable
    kind, examples = _KIND[obs]
    try:
        factor, root, dim = _parse(unit.strip())
    except Exception as exc:  # pint raises several types for text it cannot parse
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise TraceError(
            f"{where}: unknown unit {unit!r} for {obs} (pint: {detail}); {kind}, e.g. {examples}"
        ) from None
    si_factor_, si_root, _ = _parse(SI_UNITS[obs])
    if root != si_root:
        if obs == "y3_ddot" and root == "gram":
            raise TraceError(
                f"{where}: {unit!r} is the gram to pint (a mass), not the acceleration of "
                f"gravity: write 'standard_gravity' (or 'g_0', 9.80665 m/s^2) for an acceleration in g"
            )
        if obs == "Md" and unit.strip() == "Nm":
            raise TraceError(f"{where}: to pint 'Nm' is not the newton metre: write 'N*m' (or 'N m')")
        is_ = "dimensionless" if dim == "dimensionless" else dim
        raise TraceError(f"{where}: unit {unit!r} is {is_}, but {obs} is {kind} (e.g. {examples})")
    return factor / si_factor_
