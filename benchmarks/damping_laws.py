"""Each contact damping law's parameter against the coefficient of restitution it gives.

One roller impact (m_eff = 1.05 kg, the slider) at approach speed v, solved exactly by
tbsjax.model.restitution for each law, next to the closed-form calibrations
(tbsjax.model.damping_factor). Prints the tables of docs/effects.md.

    python benchmarks/damping_laws.py
"""

import jax
import jax.numpy as jnp

import tbsjax  # noqa: E402

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
from tbsjax import Params
from tbsjax.model import damping_factor, restitution

SPEEDS = (1e-3, 1e-2, 1e-1)  # m/s


def table(label, law, p, field, values):
    e_of = jax.jit(jax.vmap(lambda x, v: restitution(p.replace(**{field: x}), v_impact=v, damping=law)))
    print(f"\n{label}")
    print(f"| {field} | " + " | ".join(f"e at v = {v:g} m/s" for v in SPEEDS) + " |")
    print("|---:|" + "---:|" * len(SPEEDS))
    for x in values:
        e = e_of(jnp.full(len(SPEEDS), x), jnp.array(SPEEDS))
        print(f"| {x:.4g} | " + " | ".join(f"{float(a):.4f}" for a in e) + " |")


def main():
    p = Params.paper()
    table("paper law K δ^1.5 + μ δ^n δ̇, n = 1 (MODEL.md)", "paper", p, "mu", [2.0, 1e6, 1e7, 3.5e7, 1e8])
    chi_hc = float(damping_factor(0.9, 0.01, "hunt_crossley"))
    chi_ln = float(damping_factor(0.9, 0.01, "lankarani_nikravesh"))
    table(
        f"K δ^1.5 (1 + χ δ̇): χ for e = 0.9 at 1 cm/s by Hunt–Crossley ({chi_hc:.4g} s/m) and "
        f"by Lankarani–Nikravesh ({chi_ln:.4g} s/m)",
        "hunt_crossley",
        p,
        "chi",
        [chi_hc, chi_ln, 1.0, 30.0],
    )
    table(
        "paper law with n = 1/4: e does not depend on the impact speed",
        "paper",
        p.replace(n=0.25),
        "mu",
        [3e3, 1e4, 3e4],
    )


if __name__ == "__main__":
    main()
