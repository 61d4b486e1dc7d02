"""identify's benchmarks, one subcommand each (the bodies: benchmarks/_identify.py).

    python benchmarks/identify.py starts [records...]        # recovery from starts 10× off
    python benchmarks/identify.py truths [--out DIR]           # three truths, starts 0.1×–10×
    python benchmarks/identify.py optimizers [records...]    # optax L-BFGS vs LM
    python benchmarks/identify.py scipy                      # LM + jacfwd vs scipy least_squares
    python benchmarks/identify.py free [offset]              # a wrong clearance, r0 fixed / free
    python benchmarks/identify.py free-jacobian              # 8 free parameters: J vs FD
    python benchmarks/identify.py faults [--seed N] [--faulty-only]
    python benchmarks/identify.py faults --quasi-steady [--rpm 300] [--out DIR] [--no-warmup]
    python benchmarks/identify.py design [cost]              # `identify design` against fits
    python benchmarks/identify.py steady compare|coverage N|coverage-linear N|ratio [records...]

``python benchmarks/identify.py SUBCOMMAND --help`` says what each measures.
"""

from __future__ import annotations

import sys
from pathlib import Path

from _cli import subcommands

STARTS = """From starts 10× too low/high in each parameter, does `identify fit` recover K and μ?

Runs the default pipeline (start lattice → LM over growing windows) on the shipped
stand-ins data/rig_*.csv from the physics start and from the four corners
(K_true·10^±1, μ_true·10^±1). One compiled model is shared, so only the first fit pays
the compile."""

TRUTHS = """On three truths unlike the stand-ins', does `identify fit` reach the optimum from any start?

The truths span K 5e8–5e9 and μ 1e7–2e8 (K 5e8 μ 2e8, K 1.5e9 μ 4e7, K 5e9 μ 1e7); each
is recorded at 0.07 mm at 75 and 300 rpm by identify.synth's quasi-steady generator (its
own solver, not the fit's; cached in --out). Each is fitted from the default start and
from the four corners K·10^±1 × μ·10^±1 of its truth (`identify fit --start`), and
assessed as the command line does. A fit reaches the optimum when it converged, shows
its intervals and its ½χ² (its records re-solved at 10× the fit's tolerance, whose loss
does not jitter as the fit tolerance's does) is within 1 of the best fit's of that truth; it "says so" when
it did not converge, withheld its intervals or flagged a parameter; anything else (an
interval shown at a worse optimum) misleads."""

OPTIMIZERS = """optax L-BFGS vs Levenberg–Marquardt inside the same `identify fit` pipeline.

On the shipped stand-ins data/rig_*.csv, from the physics start and from the four
corners K_true·10^±1 × μ_true·10^±1, runs fit(..., optimizer="lbfgs") and
fit(..., optimizer="lm") side by side (same lattice, windows, stopping tolerance, one
compiled model shared; a warm-up fit first so no row pays a compile). Prints accuracy,
95% intervals, iterations, solves and seconds per fit, and the time ratio."""

SCIPY = """LM with the forward-mode Jacobian (identify) vs scipy.optimize.least_squares with
finite differences, on the same model, data and start (one run, side by side).

Both minimise the same weighted residuals over the whole shipped traces from the same
start inside the final basin (truth × (1.10, 0.90) in K, μ). scipy evaluates only the
residuals (compiled once, no Jacobian) and differences them; identify evaluates
residuals and the exact Jacobian of the discrete solve in one forward-mode pass.
Compile times are paid before timing."""

FREE = """A clearance the sidecar gets wrong, with r0 fixed and with r0 free (``--free K,mu,r0``).

data/qsr0_070um_075rpm is a quasi-steady stand-in simulated at 0.076 mm whose sidecar
says 0.070 mm (``identify synth --quasi-steady --clearance-mm 0.076 --rpm 75 --prefix
qsr0 --stated-clearance-offset-um -6``). It replaces the 75 rpm record of the README's
fit (the one that carries 98 % of K's information). Three fits of the same three records
through identify's own entry points (fit, assess, result_dict):

* r0 fixed at the sidecars' clearances: the misfit (χ²/n per record) and the bias of K, μ;
* ``--free K,mu,r0``: each record's r0 and K, μ with r0 profiled out;
* for the widening of K's interval, the README's records (right clearances) with r0
  fixed and with r0 free.

    python benchmarks/identify.py free            # all three (≈ 6–10 min on 2 cores)
    python benchmarks/identify.py free offset     # the offset record only, fixed and free"""

FREE_JACOBIAN = """The Jacobian with 8 free parameters: forward sensitivities against finite differences.

The README's three records with ``--free K,mu,r0,Md_gain``: θ has 2 + 3 × 2 = 8
coordinates. One Jacobian by the fit's path (``Problem.evaluate``: per record one solve
of the orbit with its 3 solve tangents, K, μ and r0, the gain's column in closed form)
against forward differences on the same residuals (``Problem.residuals`` at θ and at θ +
h e_k for each of the 8 coordinates, every orbit warm-started from the previous point,
as scipy's 2-point rule would evaluate them), interleaved, fastest of 3 rounds, at the
README's optimum."""

FAULTS = """Rig faults, side by side with the clean records, in one run.

Run-up mode (default): the shipped run-up stand-ins with 0.5 % of the samples replaced by
±50 σ electrical spikes, and one record whose θ1 encoder drops counts; `identify fit` must
still recover K and μ (K within 5 %, μ within 20 %, 95 % intervals containing the truth),
and report how many samples it rejected.

Quasi-steady mode (``--quasi-steady``): records made by identify.synth's quasi-steady
generator (Kvaerno5 at 1e-9, not the fit's Tsit5 orbit), 0.07 mm, ideal sensors, 2 kHz, at
300 rpm (3 cycles, 1200 samples) and 75 rpm (2 cycles, 3200 samples); the faulty copy has
0.5 % of the samples of each channel replaced by ±50 σ spikes and a 3-count slip of the
4096-count encoder half-way (at 75 rpm it makes θ1 step back), written to CSV and read
back (the reader undoes the slip). Clean and faulty fits run in the same process; the
records are cached in --out (default /tmp/tbsjax_qs_faults)."""

DESIGN = """`identify design`: its cost, its predictions against fits, and its recommendation applied.

    python benchmarks/identify.py design          # all three (≈ 10 min on 2 cores)
    python benchmarks/identify.py design cost     # the 2 × 16 grid only

1. Cost: the predicted intervals over 2 clearances × 16 speeds (75–429 rpm), 3 cycles,
   at the stand-ins' truth.
2. Prediction vs reality at the six shipped conditions whose motion repeats (0.07 and
   0.13 mm × 75, 183, 300 rpm; data/qs_*): the interval `identify design` predicts for a
   record of that condition (its cycles: 2 at 75 rpm, 3 else) against the statistical
   interval (before the solver's error is folded in) a fit of the shipped stand-in alone
   achieves; the ratio of relative half-widths.
3. The recommendation applied: the three of those six conditions that the D- and
   A-optimal selections pick, fitted jointly, against the README's three (0.07 mm at 75,
   183, 300 rpm), side by side."""

STEADY = """Quasi-steady fit (identify.fitting): speed against scipy.optimize.least_squares, and
coverage of its 95 % intervals over noise seeds. Loaded machine: ratios are measured side
by side in one run.

    python benchmarks/identify.py steady compare [records...]      # default: qs_070um 75/183/300
    python benchmarks/identify.py steady coverage N [records...]   # N noise seeds
    python benchmarks/identify.py steady coverage-linear N [records...]  # one GN step per seed
    python benchmarks/identify.py steady ratio [records...]        # J vs residual evaluation

compare: the same quasi-steady Problem (records, residuals, warm-started orbits) minimised from
the same start (truth × (1.10, 0.90), as `identify.py scipy`) by identify's LM
with the forward-sensitivity Jacobian and by scipy's least_squares ('trf', 2-point finite
differences) with a tuned step (diff_step on z) and its default step.

coverage: "clean" channels = the periodic model at the truth solved at Tsit5 1e-9 (a
tighter tolerance than the fit's 1e-6) through each record's chain; each seed adds fresh
white noise of the record's sidecar noise_std and is refitted (LM from the truth's
neighbourhood: the scan only brings a fit into the basin, ~100× wider than the
seed-to-seed scatter); coverage = fraction of seeds whose 95 % interval holds the truth.
For a record fitted by statistics the seeds perturb its cycle features through the same
noise.

coverage-linear: the same coverage linearised (cheap): the fit's model and its Jacobian at
the truth once, one Gauss–Newton step per seed."""


def parse_args(argv=None):
    ap, add = subcommands(__doc__)

    for name, text in (("starts", STARTS), ("optimizers", OPTIMIZERS)):
        add(name, text).add_argument("records", nargs="*", help="run-up records (default: data/rig_*.csv)")
    add("truths", TRUTHS).add_argument(
        "--out", type=Path, default=Path("/tmp/tbsjax_truths"), help="record cache"
    )
    add("scipy", SCIPY)
    add("free", FREE).add_argument("which", nargs="?", default="all", choices=("all", "offset"))
    add("free-jacobian", FREE_JACOBIAN)
    f = add("faults", FAULTS)
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--faulty-only", action="store_true", help="run-up mode: skip the clean fit")
    f.add_argument("--quasi-steady", action="store_true", help="quasi-steady mode")
    f.add_argument("--rpm", type=float, default=None, help="quasi-steady: one speed (default: 300 and 75)")
    f.add_argument(
        "--out", type=Path, default=Path("/tmp/tbsjax_qs_faults"), help="quasi-steady: record cache"
    )
    f.add_argument("--no-warmup", action="store_true", help="quasi-steady: no warm-up fit before timing")
    add("design", DESIGN).add_argument("which", nargs="?", default="all", choices=("all", "cost"))
    s = add("steady", STEADY).add_subparsers(
        dest="steady_cmd", metavar="compare|coverage|coverage-linear|ratio"
    )
    records = dict(nargs="*", help="records (default: data/qs_070um at 75, 183, 300 rpm)")
    s.add_parser("compare", help="speed against scipy (the default)").add_argument("records", **records)
    for name, how in (("coverage", "a full refit"), ("coverage-linear", "one Gauss–Newton step")):
        c = s.add_parser(name, help=f"coverage of the 95 %% intervals over N noise seeds, {how} per seed")
        c.add_argument("n_seeds", type=int)
        c.add_argument("records", **records)
    s.add_parser("ratio", help="Jacobian against residual evaluation").add_argument("records", **records)
    return ap.parse_args(argv)


def main(argv=None):
    a = parse_args(argv)
    import tbsjax

    tbsjax.configure()  # an entry point: 64-bit mode, compilation cache
    import _identify as B

    if a.cmd == "starts":
        B.run_starts(a.records)
    elif a.cmd == "truths":
        B.run_truths(a.out)
    elif a.cmd == "optimizers":
        B.run_optimizers(a.records)
    elif a.cmd == "scipy":
        B.run_scipy()
    elif a.cmd == "free":
        B.run_free(a.which)
    elif a.cmd == "free-jacobian":
        B.run_free_jacobian()
    elif a.cmd == "faults":
        if a.quasi_steady:
            rpms = [a.rpm] if a.rpm is not None else [300.0, 75.0]
            B.run_faults_quasi_steady(a.seed, a.out, rpms, warmup=not a.no_warmup)
        else:
            B.run_faults(a.seed, faulty_only=a.faulty_only)
    elif a.cmd == "design":
        B.run_design(a.which)
    elif a.cmd == "steady":
        cmd = a.steady_cmd or "compare"
        records = getattr(a, "records", [])
        if cmd == "ratio":
            B.steady_ratio(records)
        elif cmd == "compare":
            B.steady_compare(records)
        elif cmd == "coverage":
            B.steady_coverage(a.n_seeds, records)
        else:
            B.steady_coverage_linear(a.n_seeds, records)


if __name__ == "__main__":
    sys.exit(main())
