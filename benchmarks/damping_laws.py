"""Each contact damping law's parameter against the coefficient of restitution it gives.

One roller impact (m_eff = 1.05 kg, the slider) at approach speed v, solved exactly by
tbsjax.model.restitution for each law, next to the closed-form calibrations
(tbsjax.model.damping_factor). Prints the tables of docs/effects.md; with ``--plot`` also
draws e against v for each law (the figure at the top of docs/effects.md).

    python benchmarks/damping_laws.py
    python benchmarks/damping_laws.py --plot docs/img/restitution.png
"""

import argparse

import jax
import jax.numpy as jnp

import tbsjax  # noqa: E402

tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
from tbsjax import Params
from tbsjax.io import save_figure, subplots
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


def plot(path, p):
    """e against the approach speed, one line per law and value."""
    v = jnp.logspace(-3, -1, 41)
    chi_hc = float(damping_factor(0.9, 0.01, "hunt_crossley"))
    lines = [
        ("paper law, n = 1, μ = 2 (the paper)", "paper", p, "mu", 2.0),
        ("paper law, n = 1, μ = 3.5e7 (the tests' damped case)", "paper", p, "mu", 3.5e7),
        (
            "paper law, n = 1, μ = 7.83e7, K = 2e9 (the rig stand-ins)",
            "paper",
            p.replace(K=2e9),
            "mu",
            7.83e7,
        ),
        (f"Hunt–Crossley, χ = {chi_hc:.3g} s/m (e = 0.9 at 1 cm/s)", "hunt_crossley", p, "chi", chi_hc),
        ("paper law, n = 1/4, μ = 1e4", "paper", p.replace(n=0.25), "mu", 1e4),
    ]
    fig, ax = subplots(figsize=(7.5, 4.2))
    for label, law, base, field, x in lines:
        e_of = jax.jit(jax.vmap(lambda vv: restitution(base.replace(**{field: x}), v_impact=vv, damping=law)))
        ax.semilogx(v, e_of(v), label=label)
    ax.set(xlabel="approach speed v (m/s)", ylabel="coefficient of restitution e", ylim=(0, 1.05))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    save_figure(
        fig,
        path,
        title="One roller impact (m_eff = 1.05 kg, K = 1e9 N/m^1.5 unless stated): e against v per damping law",
    )
    print(f"wrote {path}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plot", default=None, help="also write the e(v) figure (PNG) here")
    args = ap.parse_args()
    p = Params.paper()
    if args.plot:
        plot(args.plot, p)
    table(
        "paper law K δ^1.5 + μ δ^n δ̇, n = 1 (docs/conventions.md)",
        "paper",
        p,
        "mu",
        [2.0, 1e6, 1e7, 3.5e7, 1e8],
    )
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
