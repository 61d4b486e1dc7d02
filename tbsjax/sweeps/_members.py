"""A sweep's members on a device mesh.

The figures of one member's solve, the host arrays placed along the mesh, and one
program run over every device's share. Shared by
the plain chunks and the steady ones (neither imports the other's module for these).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ..solve._config import SolverConfig

MESH_AXIS = "members"
"""The mesh axis along which a sweep's members are sharded."""


def member_figures(raw) -> dict[str, jnp.ndarray]:
    """The per-member figures of a sweep from one solve.

    Args:
        raw: a [`RawSolution`][tbsjax.RawSolution] whose scene computed [`SWEEP_OUTPUTS`][tbsjax.sweeps.SWEEP_OUTPUTS].

    Returns:
        dict[str, jax.Array]: ``delta_alpha`` (rad), ``eta_Md`` (N·m),
        ``max_abs_y3_ddot`` (m/s²), ``max_contact_force`` (N) (NaN for a failed
        member), ``contact_fraction`` (3,), ``steps``, ``rejected_steps``, ``status``,
        ``ok``; all () but the fractions.
    """
    obs = raw.observables
    force = jnp.stack([obs[f"Fa_{i}"] for i in (1, 2, 3)])  # (3, N)
    lam = jnp.stack([obs[f"lam_{i}"] for i in (1, 2, 3)])
    return {
        "delta_alpha": raw.merit["delta_alpha"],
        "eta_Md": raw.merit["eta_Md"],
        "max_abs_y3_ddot": jnp.max(jnp.abs(obs["y3_ddot"])),
        "max_contact_force": jnp.max(force),
        "contact_fraction": jnp.mean(lam, axis=-1),  # (3,)
        "steps": raw.steps,
        "rejected_steps": raw.rejected_steps,
        "status": raw.status,
        "ok": raw.ok,
    }


def shard_members(mesh: Mesh, solver: SolverConfig, fn, n_args: int):
    """The jit of fn(*member-axis arrays) -> (member-axis outputs, per-device stats).

    Each device runs its own loops over its share (shard_map; one device: plain jit).
    """
    if mesh.devices.size == 1:
        return jax.jit(fn)
    member = NamedSharding(mesh, PartitionSpec(MESH_AXIS))
    if solver.implicit and solver.newton != "fused":  # see _chunk_function
        return jax.jit(
            fn, in_shardings=(member,) * n_args, out_shardings=(member, NamedSharding(mesh, PartitionSpec()))
        )
    spec = PartitionSpec(MESH_AXIS)
    return jax.jit(
        jax.shard_map(fn, mesh=mesh, in_specs=(spec,) * n_args, out_specs=(spec, spec), check_vma=False)
    )


def _put(tree, sharding):
    """Place a host pytree (leading member axis) on the mesh.

    Every process passes the same full arrays and contributes its addressable shards
    (multi-host safe).
    """

    def one(x):
        x = np.asarray(x)
        return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])

    return jax.tree.map(one, tree)


def member_arrays(mesh: Mesh, *arrays):
    """Host arrays with a leading member (or device) axis, placed along the mesh."""
    sharding = NamedSharding(mesh, PartitionSpec(MESH_AXIS))
    return tuple(_put(a, sharding) for a in arrays)
