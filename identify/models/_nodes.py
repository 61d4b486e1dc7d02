"""Node states of a record's own motion, read from its data.

A record that does not repeat is fitted as the trajectory it is (multiple shooting: one
free state per node). Its nodes must start near the record's motion, not near a motion
settled at the start's parameters, whose impacts fall elsewhere. The state is
y = (θ2, α, β, θ̇2, α̇, β̇) (the fit scene, identify.models.FIT_SCENE); at a node:

* **α, α̇**: a local polynomial through the measured α channel (its samples are the
  integrating ADC's means over (t_i − Δ, t_i], so each is placed at its points'
  centroid; an eddy-current α is sin α, inverted);
* **θ1, ω**: a straight line through the encoder's θ1 (constant crank speed);
* **θ2, θ̇2**: the tripod-centre constraint: the tripod centre A stays within the
  clearance of the groove's axis (y = 0), so l1 sin θ1 − l2 sin θ2 + l3 sin α = 0, and
  its time derivative for θ̇2. The eccentricity it leaves out (≤ r0 + δ) is an error of
  r0/l2 in θ2 (0.9 mrad at 0.13 mm, ~2 of θ2's state scales);
* **β, β̇** (the groove's turn): not observed; given by the caller (a settled state's,
  or 0).

What it recovers on the project's stand-ins, against the generator's true states, is in
docs/identify-measurements.md (made by tools/record_nodes.py).
"""

from __future__ import annotations

import math

import numpy as np

from tbsjax import InputError

__all__ = ["NODE_DEGREE", "NODE_HALF_WINDOW", "crank_line", "nodes_from_data"]

#: the local polynomial's degree and half-width (samples) for α and α̇ at a node: at
#: 1 kHz ±3 samples span 6 ms, within which α between impacts is a smooth curve (a
#: revolution is 140 ms at 429 rpm); measured on the stand-ins (tools/record_nodes.py)
NODE_DEGREE = 2
NODE_HALF_WINDOW = 3


def crank_line(t, theta1) -> tuple[float, float]:
    """(θ1 at t[0], ω): the least-squares line through an encoder's unwrapped θ1 (rad, rad/s)."""
    t = np.asarray(t, float)
    A = np.stack([np.ones_like(t), t - t[0]], axis=1)
    coef, *_ = np.linalg.lstsq(A, np.asarray(theta1, float), rcond=None)
    return float(coef[0]), float(coef[1])


def nodes_from_data(
    trace,
    params,
    indices,
    *,
    hidden=(0.0, 0.0),
    degree: int = NODE_DEGREE,
    half_window: int = NODE_HALF_WINDOW,
) -> np.ndarray:
    """The state (θ2, α, β, θ̇2, α̇, β̇) at each node sample, from the record's α and θ1.

    Args:
        trace: the identify.records.MeasuredTrace (its α channel and θ1 column; its
            sensor chain says how α was sampled).
        params: tbsjax.Params with the mechanism's lengths (l1, l2, l3).
        indices: sample positions of the nodes (each node at t_0 + index·Δ; fractional
            and −1 allowed: a node between samples, or where the first ADC window opens).
        hidden: (β, β̇) at every node, or an (n_nodes, 2) array of them.
        degree: the local polynomial's degree for α.
        half_window: samples on each side of the node that the polynomial fits.

    Returns:
        (n_nodes, 6) states.

    Raises:
        InputError: no α channel, or a node whose window holds too few valid samples.
    """
    alpha = trace.channels.get("alpha")
    if alpha is None or not np.any(np.isfinite(alpha)):
        raise InputError(f"{trace.path.name}: nodes from the data need the alpha channel")
    chain = trace.chain
    x = np.asarray(alpha, float)
    if chain.alpha_from_eddy:
        x = np.arcsin(np.clip(x, -1.0, 1.0))
    dt, m = trace.dt, chain.oversample
    t = np.asarray(trace.t, float) - float(trace.t[0])
    centre = t - dt * (m - 1) / (2.0 * m)  # the ADC's mean over its m points sits here
    th0, omega = crank_line(t, trace.theta1)
    l1, l2, l3 = float(params.l1), float(params.l2), float(params.l3)
    pos = np.asarray(indices, float)
    hid = np.broadcast_to(np.asarray(hidden, float), (pos.size, 2))
    out = np.zeros((pos.size, 6))
    valid = np.isfinite(x)
    for k, i in enumerate(pos):
        c = int(round(i))
        lo, hi = max(0, c - half_window), min(trace.n, c + half_window + 1)
        lo, hi = (0, min(trace.n, 2 * half_window + 1)) if hi - lo < half_window + 1 and lo == 0 else (lo, hi)
        sel = np.arange(lo, hi)[valid[lo:hi]]
        if sel.size < degree + 2:
            raise InputError(
                f"{trace.path.name}: node at sample {i:g}: {sel.size} valid alpha samples within "
                f"±{half_window} (need ≥ {degree + 2})"
            )
        t_node = i * dt
        # the polynomial in (t − t_node), in units of dt: well conditioned at any rate
        s = (centre[sel] - t_node) / dt
        coef = np.polynomial.polynomial.polyfit(s, x[sel], degree)
        a, a_dot = float(coef[0]), float(coef[1]) / dt
        th1 = th0 + omega * t_node
        sin2 = (l1 * math.sin(th1) + l3 * math.sin(a)) / l2
        th2 = math.asin(max(-1.0, min(1.0, sin2)))
        th2_dot = (l1 * math.cos(th1) * omega + l3 * math.cos(a) * a_dot) / (l2 * math.cos(th2))
        out[k] = (th2, a, hid[k, 0], th2_dot, a_dot, hid[k, 1])
    return out
