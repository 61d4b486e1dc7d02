"""Scene files: one run described in TOML (stdlib ``tomllib``), parameters in rig units.

A scene file has up to four tables; every key is optional and every unknown key is an
[`InputError`][tbsjax.InputError] naming it::

    description = "the paper's rig, damped"      # free text, kept in the sidecar
    [scene]      # tbsjax.Scene fields: joint, gravity, groove_rotation, damping,
                 # groove_friction, drive, outputs (list of names), energy_audit
    [params]     # clearance_mm, rpm (rig units) and any other tbsjax.Params field by its
                 # SI name: K (N/m^1.5), mu, n, chi (s/m), g, masses, friction_viscous, ...
    [solver]     # tbsjax.SolverConfig fields: name, rtol, atol, max_steps, newton, ...
    [run]        # cycles, samples

The clearance and the crank speed are given only as ``clearance_mm`` and ``rpm``
(``r0`` and ``omega`` are refused, so a file has one spelling of each). A parameter
that the file's own scene does not use is an error naming it (``params.mu`` with
``damping = "hunt_crossley"`` would silently do nothing), as is any combination the
[`Scene`][tbsjax.Scene] refuses.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

from .._errors import InputError
from ..model._params import Params
from ..model._scene import Scene
from ..solve._config import SolverConfig

RUN_KEYS = ("cycles", "samples")
TOP_KEYS = ("description", "scene", "params", "solver", "run")
#: Params fields that a file must give in rig units instead
RIG_SPELLING = {"r0": "clearance_mm", "omega": "rpm"}


def parameters_used(scene: Scene) -> set[str]:
    """The parameters whose value a scene reads.

    Always: masses, lengths, inertias, crank speed, initial angle. The rest only when the
    effect that reads them is on, so a file cannot set a value that would be ignored.

    Args:
        scene: the [`Scene`][tbsjax.Scene].

    Returns:
        set[str]: Params field names, with the rig spelling ``clearance_mm`` / ``rpm``
        for r0 / omega.
    """
    effect_specific = {
        "g",
        "K",
        "mu",
        "n",
        "chi",
        "clearance_mm",
        "J4",
        "friction_viscous",
        "friction_coulomb",
        "friction_smoothing",
        "motor_slope",
        "flywheel_inertia",
    }
    names = {f.name for f in fields(Params)} - set(RIG_SPELLING) | set(RIG_SPELLING.values())
    used = names - effect_specific
    if scene.gravity:
        used.add("g")
    if scene.joint == "clearance":
        used |= {"K", "clearance_mm"}
        used |= {
            "paper": {"mu", "n"},
            "hunt_crossley": {"chi"},
            "lankarani_nikravesh": {"chi"},
            "none": set(),
        }[scene.damping]
    if scene.groove_rotation and scene.joint == "clearance":
        used.add("J4")
    used |= {
        "off": set(),
        "viscous": {"friction_viscous"},
        "coulomb": {"friction_coulomb", "friction_smoothing"},
    }[scene.groove_friction]
    if scene.drive == "motor":
        used |= {"motor_slope", "flywheel_inertia"}
    return used


def check_parameters_used(scene: Scene, names, where: str = "params."):
    """InputError naming the first parameter in `names` that `scene` would ignore."""
    used = parameters_used(scene)
    for k in names:
        if k not in used:
            raise InputError(
                f"{where}{k}: not used by this scene ({why_unused(k, scene)}); "
                "remove it or switch the effect on"
            )


def why_unused(name, scene):
    """Why a scene does not read a parameter, for an error message.

    Args:
        name: a parameter [`parameters_used`][tbsjax.io.parameters_used] leaves out (rig spelling).
        scene: the [`Scene`][tbsjax.Scene].

    Returns:
        str: the setting that leaves it unused, e.g. ``"gravity = false"``.
    """
    if name == "g":
        return "gravity = false"
    if name in ("K", "clearance_mm") or (scene.joint == "ideal" and name in ("mu", "n", "chi")):
        return "joint = 'ideal' has no contact"
    if name in ("mu", "n", "chi"):
        return f"damping = {scene.damping!r}"
    if name == "J4":
        return "groove_rotation = false" if scene.joint == "clearance" else "joint = 'ideal'"
    if name.startswith("friction_"):
        return f"groove_friction = {scene.groove_friction!r}"
    return f"drive = {scene.drive!r}"


@dataclass(frozen=True)
class SceneFile:
    """A parsed, validated scene file: the static scene and solver, parameters, run size.

    Attributes:
        scene: the file's [`Scene`][tbsjax.Scene].
        params: the file's keyword arguments for
            [`Params.from_rig`][tbsjax.Params.from_rig] (``clearance_mm``, ``rpm`` and SI
            fields).
        solver: the file's [`SolverConfig`][tbsjax.SolverConfig].
        cycles: revolutions to integrate, None where the file leaves it out.
        samples: saved samples per cycle, None where the file leaves it out.
        description: the file's free text (kept in the sidecar).
        source: where it was read from (a path, or ``"<dict>"``).
    """

    scene: Scene = Scene()
    params: dict = field(default_factory=dict)
    solver: SolverConfig = SolverConfig()
    cycles: int | None = None
    samples: int | None = None
    description: str = ""
    source: str = "<dict>"

    def build_params(self, **overrides) -> Params:
        """The parameters of the file's values updated by overrides.

        An ideal joint without a clearance given gets clearance_mm = 0 so the sidecar
        does not report a clearance that was never simulated.

        Args:
            **overrides: values replacing the file's (rig spelling: ``clearance_mm``,
                ``rpm``; other fields SI).

        Returns:
            Params: validated parameters.

        Raises:
            InputError: a value out of range.
        """
        kw = dict(self.params)
        kw.update(overrides)
        if self.scene.joint == "ideal":
            kw.setdefault("clearance_mm", 0.0)
        return Params.from_rig(**kw)


def _check_keys(table, allowed, where):
    if not isinstance(table, dict):
        raise InputError(f"{where}: must be a table, got {type(table).__name__}")
    for k in table:
        if k not in allowed:
            raise InputError(f"{where}{'.' if where else ''}{k}: unknown key; allowed: {', '.join(allowed)}")


def _number(where, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"{where}: must be a number, got {v!r}")
    return float(v)


def parse_scene(data: dict, source: str = "<dict>") -> SceneFile:
    """Validate a parsed scene file and build its [`SceneFile`][tbsjax.io.SceneFile].

    Args:
        data: the TOML document as a dict (tables ``scene``, ``params``, ``solver``,
            ``run`` and ``description``).
        source: where it came from, for messages.

    Returns:
        SceneFile: the validated contents.

    Raises:
        InputError: an unknown key, a bad value, a parameter the scene does not use, or
            a combination the Scene refuses (the message names the key).
    """
    _check_keys(data, TOP_KEYS, "")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise InputError(f"description: must be a string, got {desc!r}")

    scene_tab = data.get("scene", {})
    _check_keys(scene_tab, tuple(f.name for f in fields(Scene)), "scene")
    scene_kw = dict(scene_tab)
    if "outputs" in scene_kw:
        outs = scene_kw["outputs"]
        if isinstance(outs, str) or not isinstance(outs, list) or not all(isinstance(o, str) for o in outs):
            raise InputError(f"scene.outputs: must be a list of observable names, got {outs!r}")
        scene_kw["outputs"] = tuple(outs)
    try:
        scene = Scene(**scene_kw)
    except InputError as exc:  # name the table the key came from
        raise InputError(f"scene.{exc}") from None

    param_tab = data.get("params", {})
    allowed = tuple(["clearance_mm", "rpm"] + [f.name for f in fields(Params) if f.name not in RIG_SPELLING])
    if isinstance(param_tab, dict):
        for k in param_tab:
            if k in RIG_SPELLING:
                raise InputError(f"params.{k}: give it in rig units as {RIG_SPELLING[k]}")
    _check_keys(param_tab, allowed, "params")
    params = {k: _number(f"params.{k}", v) for k, v in param_tab.items()}
    check_parameters_used(scene, params)

    solver_tab = data.get("solver", {})
    _check_keys(solver_tab, tuple(f.name for f in fields(SolverConfig)), "solver")
    try:
        solver = SolverConfig(**solver_tab)
    except InputError as exc:
        raise InputError(f"solver.{exc}") from None

    run_tab = data.get("run", {})
    _check_keys(run_tab, RUN_KEYS, "run")
    run = {}
    for k in RUN_KEYS:
        if k in run_tab:
            v = run_tab[k]
            if isinstance(v, bool) or not isinstance(v, int) or v < (1 if k == "cycles" else 2):
                raise InputError(f"run.{k}: must be an integer >= {1 if k == 'cycles' else 2}, got {v!r}")
            run[k] = v
    sf = SceneFile(scene, params, solver, run.get("cycles"), run.get("samples"), desc, source)
    try:
        sf.build_params()  # every value in its allowed range
    except InputError as exc:
        raise InputError(f"params.{exc}") from None
    return sf


def load_scene(path) -> SceneFile:
    """Read and validate a scene file (TOML; the module docstring gives its layout).

    Args:
        path: the file.

    Returns:
        SceneFile: the validated contents.

    Raises:
        InputError: a missing file, invalid TOML, or a bad key or value (the message
            names the file and the key).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"--scene: no such file {str(path)!r}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None
    try:
        return parse_scene(data, source=str(path))
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
