"""The model: parameters, the static scene, kinematics, Kane's equations, one module per effect, the consistent vector field, the nominal mechanism, observables."""

from . import _kane as kane
from . import _nominal as nominal
from ._effects import ContactState as ContactState
from ._effects import contact_force as contact_force
from ._effects import crank_motion as crank_motion
from ._effects import damping_factor as damping_factor
from ._effects import eccentricity as eccentricity
from ._effects import gravity_force as gravity_force
from ._effects import gravity_potential as gravity_potential
from ._effects import groove_friction_force as groove_friction_force
from ._effects import motor_torque as motor_torque
from ._effects import tbs_contact as tbs_contact
from ._equations import LENGTH_SCALE as LENGTH_SCALE
from ._equations import RATE_SCALE as RATE_SCALE
from ._equations import Evaluation as Evaluation
from ._equations import evaluate as evaluate
from ._equations import mechanical_energy as mechanical_energy
from ._equations import n_states as n_states
from ._equations import state_scale as state_scale
from ._equations import unpack as unpack
from ._equations import vector_field as vector_field
from ._kinematics import BodyKinematics as BodyKinematics
from ._kinematics import Trig as Trig
from ._kinematics import bodies as bodies
from ._kinematics import trig as trig
from ._observe import DYNAMIC_OBSERVABLES as DYNAMIC_OBSERVABLES
from ._observe import figures_of_merit as figures_of_merit
from ._observe import observe as observe
from ._observe import observe_ideal as observe_ideal
from ._params import MM as MM
from ._params import RPM as RPM
from ._params import Params as Params
from ._restitution import energy_loss as energy_loss
from ._restitution import hertz_duration as hertz_duration
from ._restitution import mu_for_restitution as mu_for_restitution
from ._restitution import restitution as restitution
from ._scene import CONTACT_OBSERVABLES as CONTACT_OBSERVABLES
from ._scene import DAMPINGS as DAMPINGS
from ._scene import DRIVES as DRIVES
from ._scene import FRICTIONS as FRICTIONS
from ._scene import JOINTS as JOINTS
from ._scene import OBSERVABLES as OBSERVABLES
from ._scene import UNITS as UNITS
from ._scene import Scene as Scene

__all__ = [
    "kane",
    "nominal",
    "BodyKinematics",
    "CONTACT_OBSERVABLES",
    "ContactState",
    "DAMPINGS",
    "DRIVES",
    "DYNAMIC_OBSERVABLES",
    "Evaluation",
    "FRICTIONS",
    "JOINTS",
    "LENGTH_SCALE",
    "MM",
    "OBSERVABLES",
    "Params",
    "RATE_SCALE",
    "RPM",
    "Scene",
    "Trig",
    "UNITS",
    "bodies",
    "contact_force",
    "crank_motion",
    "damping_factor",
    "eccentricity",
    "energy_loss",
    "evaluate",
    "figures_of_merit",
    "gravity_force",
    "gravity_potential",
    "groove_friction_force",
    "hertz_duration",
    "mechanical_energy",
    "motor_torque",
    "mu_for_restitution",
    "n_states",
    "observe",
    "observe_ideal",
    "restitution",
    "state_scale",
    "tbs_contact",
    "trig",
    "unpack",
    "vector_field",
]
