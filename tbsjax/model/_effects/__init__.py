"""One module per physical effect; each returns its generalized force Q (shape (4,))."""

from .drive import crank_motion, motor_torque
from .gravity import gravity_force, gravity_potential
from .groove_friction import groove_friction_force
from .tbs_contact import ContactState, contact_force, damping_factor, eccentricity, tbs_contact

__all__ = [
    "ContactState",
    "contact_force",
    "damping_factor",
    "crank_motion",
    "eccentricity",
    "gravity_force",
    "gravity_potential",
    "groove_friction_force",
    "motor_torque",
    "tbs_contact",
]
