"""The crank drive.

'constant_speed' (paper assumption 3): θ1 = θ10 + ω t, u̇1 = 0; the first Kane
equation then gives the torque M_d the motor must supply.
'motor': a DC motor whose torque falls linearly with speed, M_d = c_m·(ω − θ̇1)
(no-load speed ω, slope c_m = motor_slope N·m·s), drives the crank through a
flywheel of inertia flywheel_inertia, so the crank speed fluctuates as on the rig.
"""


def crank_motion(t, p):
    """The prescribed crank motion of the constant-speed drive, θ1 = θ10 + ω t.

    Args:
        t: time (s).
        p: the [`Params`][tbsjax.Params] (θ10, ω).

    Returns:
        tuple: θ1 (rad) and θ̇1 = ω (rad/s), of t's shape.
    """
    return p.theta10 + p.omega * t, p.omega + 0.0 * t


def motor_torque(u1, p):
    """The DC motor's torque–speed line, M_d = c_m (ω − θ̇1).

    Args:
        u1: crank speed θ̇1 (rad/s).
        p: the [`Params`][tbsjax.Params] (ω the no-load speed, motor_slope c_m).

    Returns:
        The torque on the crank (N·m), of u1's shape.
    """
    return p.motor_slope * (p.omega - u1)


__all__ = ["crank_motion", "motor_torque"]
