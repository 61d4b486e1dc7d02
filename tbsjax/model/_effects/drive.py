"""The crank drive.

'constant_speed' (paper assumption 3): θ1 = θ10 + ω t, u̇1 = 0; the first Kane
equation then gives the torque M_d the motor must supply.
'motor': a DC motor whose torque falls linearly with speed, M_d = c_m·(ω − θ̇1)
(no-load speed ω, slope c_m = motor_slope N·m·s), drives the crank through a
flywheel of inertia flywheel_inertia, so the crank speed fluctuates as on the rig.
"""

import jax.numpy as jnp


def crank_motion(t, p):
    """Prescribed (θ1, θ̇1) at time t for the constant-speed drive."""
    return p.theta10 + p.omega * t, p.omega + 0.0 * t


def motor_torque(u1, p):
    """DC-motor torque–speed line (N·m)."""
    return p.motor_slope * (p.omega - u1)


__all__ = ["crank_motion", "motor_torque", "jnp"]
