"""Mutation check: do the tests catch realistic bugs?

Each mutant is one deliberate bug — (file, exact original snippet, replacement) — applied
alone to the source; the tests that should catch it run (a short pytest selection,
default-run tests first, then the stress ones for a survivor), and the mutant is
*killed* when they fail. The file is restored afterwards whatever happens (try/finally),
and at the end `git diff` of every mutated file must be empty.

    python tools/mutants.py                 # all mutants, default tests (+ stress for survivors)
    python tools/mutants.py --list          # the table of mutants, nothing run
    python tools/mutants.py --only esdirk-accept-unconverged,pool-refill-twice
    python tools/mutants.py --no-stress --timeout 900 --json /tmp/mutants.json

A snippet that is not found exactly once is an error (the code moved: update the
mutant), never a silent pass. Record of a run: docs/testing.md.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parents[1] / "benchmarks"))  # benchmarks/_timing.py
from _timing import clock

ROOT = Path(__file__).resolve().parents[1]

# test selections (node ids or files; -k expressions where a file is too broad)
PHYSICS = [
    "tests/test_core.py::test_partial_velocities_match_appendix_a",
    "tests/test_core.py::test_nominal_torque_is_energy_rate",
    "tests/test_core.py::test_contact_generalized_force_is_potential_gradient",
    "tests/test_core.py::test_damping_never_pulls",
    "tests/test_core.py::test_energy_balance",
]
REFERENCE = ["tests/test_reference_solutions.py"]
UNCERTAINTY = ["tests/test_uncertainty_rules.py"]
SWEEP = [
    "tests/test_sweep.py::test_grid_order_and_shape",
    "tests/test_sweep.py::test_members_equal_single_simulate",
    "tests/test_sweep.py::test_failing_member_reports_status_and_spares_others",
    "tests/test_sweep.py::test_pool_equals_lockstep_and_wastes_less",
    "tests/test_sweep.py::test_pool_figures_of_a_failed_member_and_padding",
]
SYNTH = [
    "tests/test_synth_reproducible.py::test_identify_synth_is_byte_for_byte_reproducible",
    "tests/test_synth_reproducible.py::test_synth_sample_times_and_noise_are_as_documented",
    "tests/test_synth_reproducible.py::test_sensor_chain_against_closed_forms",
]
CLI = ["tests/test_core.py::test_cli_simulate_writes_trace_sidecar_plot"]
OBSERVED = ["tests/test_observables.py"]
CHAIN = ["tests/test_sensor_chain.py"] + SYNTH

_FINISH_MASK = "obs = {k: jnp.where(ok, v, nan) for k, v in obs.items()}"


def _shifted(name: str) -> str:
    """The saved-sample mask of `finish` with channel `name` moved one sample late."""
    return f"obs = {{k: jnp.where(ok, jnp.roll(v, 1) if k == {name!r} else v, nan) for k, v in obs.items()}}"


def _channel_mutants(channel: str, snippet: str, value: str):
    """Scale 1 %, sign and one-sample shift of one observed channel (`snippet` sets it to
    `value` in tbsjax/model/_observe.py)."""
    return [
        Mutant(
            f"observe-{channel}-scale-1pc",
            "tbsjax/model/_observe.py",
            snippet,
            snippet.replace(f"= {value}", f"= 1.01 * {value}", 1),
            OBSERVED,
            what=f"{channel} 1 % too large",
        ),
        Mutant(
            f"observe-{channel}-sign",
            "tbsjax/model/_observe.py",
            snippet,
            snippet.replace(f"= {value}", f"= -{value}", 1),
            OBSERVED,
            what=f"{channel} with the wrong sign",
        ),
        Mutant(
            f"observe-{channel}-shift",
            "tbsjax/solve/_simulate.py",
            _FINISH_MASK,
            _shifted(channel),
            OBSERVED,
            what=f"{channel} saved one sample late",
        ),
    ]


@dataclass
class Mutant:
    name: str
    path: str
    original: str
    replacement: str
    tests: list
    stress: list = field(default_factory=list)
    what: str = ""


MUTANTS = [
    # --- physics -------------------------------------------------------------------------
    Mutant(
        "kinematics-partial-velocity-sign",
        "tbsjax/model/_kinematics.py",
        "d2 = jnp.stack([-s2, -c2])  # d e2/dθ2",
        "d2 = jnp.stack([-s2, c2])  # d e2/dθ2",
        PHYSICS,
        what="sign of d e2/dθ2 in the link's and slider's partial velocities",
    ),
    Mutant(
        "kinematics-crank-bias",
        "tbsjax/model/_kinematics.py",
        "a_bias=-p.rho1 * u1**2 * jnp.stack([c1, s1]),",
        "a_bias=p.rho1 * u1**2 * jnp.stack([c1, s1]),",
        ["tests/test_core.py::test_nominal_joint_forces_balance"] + PHYSICS,
        what="sign of the crank's centripetal acceleration (equivalent: see docs/testing.md)",
    ),
    Mutant(
        "kinematics-slider-bias",
        "tbsjax/model/_kinematics.py",
        "- p.rho3 * u3**2 * jnp.stack([cg, sg])",
        "+ p.rho3 * u3**2 * jnp.stack([cg, sg])",
        PHYSICS,
        what="sign of the slider's centripetal term about the tilt axis",
    ),
    Mutant(
        "hertz-exponent",
        "tbsjax/model/_effects/tbs_contact.py",
        "elastic = p.K * safe_pow_half(delta, 1)",
        "elastic = p.K * delta",
        PHYSICS,
        what="Hertz δ^1.5 → δ^1",
    ),
    Mutant(
        "damping-sign",
        "tbsjax/model/_effects/tbs_contact.py",
        "total = elastic + p.mu * safe_pow(delta, p.n) * delta_dot",
        "total = elastic - p.mu * safe_pow(delta, p.n) * delta_dot",
        PHYSICS
        + ["tests/test_reference_solutions.py::test_restitution_against_scipy_of_the_hertz_damped_impact"],
        what="contact damping force sign",
    ),
    Mutant(
        "gravity-sign",
        "tbsjax/model/_effects/gravity.py",
        "return -p.g * sum(b.mass * b.v[1] for b in bodies)",
        "return p.g * sum(b.mass * b.v[1] for b in bodies)",
        PHYSICS,
        what="gravity's generalized force along +y",
    ),
    Mutant(
        "md0-missing-gravity-term",
        "tbsjax/model/_nominal.py",
        "return 0.5 * dM * p.omega**2 + dV",
        "return 0.5 * dM * p.omega**2",
        PHYSICS,
        what="M_d0 without V′ (the gravity term)",
    ),
    # --- units at the edges --------------------------------------------------------------
    Mutant(
        "rpm-as-rad-per-s",
        "tbsjax/model/_params.py",
        'si_fields["omega"] = float(rpm) * RPM',
        'si_fields["omega"] = float(rpm) * 0.1',
        ["tests/test_reference_solutions.py::test_rig_units_are_converted_at_the_edge"] + CLI,
        what="rpm → rad/s with 0.1 instead of 2π/60 at the rig-unit edge",
    ),
    Mutant(
        "clearance-mm-as-m",
        "tbsjax/model/_params.py",
        'si_fields["r0"] = float(clearance_mm) * MM',
        'si_fields["r0"] = float(clearance_mm) * 1e-2',
        ["tests/test_reference_solutions.py::test_rig_units_are_converted_at_the_edge"] + CLI,
        what="clearance in mm scaled as cm (r0 10× too large)",
    ),
    # --- sampling, observation -----------------------------------------------------------
    Mutant(
        "sample-time-off-by-one",
        "tbsjax/solve/_simulate.py",
        "return (cycles - 1.0) * T + T * jnp.arange(samples) / samples",
        "return (cycles - 1.0) * T + T * jnp.arange(1, samples + 1) / samples",
        ["tests/test_reference_solutions.py::test_default_simulate_matches_a_tight_dopri8_reference"],
        what="saved crank angles shifted by one sample",
    ),
    Mutant(
        "synth-sample-time-off-by-one",
        "identify/synth/_generate.py",
        "return np.arange(1, spec.n_samples + 1) / spec.sample_rate_hz",
        "return np.arange(spec.n_samples) / spec.sample_rate_hz",
        SYNTH,
        what="DAQ sample i at i ms instead of (i + 1) ms",
    ),
    Mutant(
        "sensor-chain-ignored",
        "identify/records/_sensors.py",
        'first_order_lowpass(fine["y3_ddot"], dt_fine, chain.accel_cutoff_hz)',
        'fine["y3_ddot"]',
        SYNTH,
        what="accelerometer low-pass skipped",
    ),
    Mutant(
        "finish-nan-mask-dropped",
        "tbsjax/solve/_simulate.py",
        "obs = {k: jnp.where(ok, v, nan) for k, v in obs.items()}",
        "obs = {k: v for k, v in obs.items()}",
        SWEEP,
        what="a failed member's observables not set to NaN",
    ),
    # --- solver --------------------------------------------------------------------------
    Mutant(
        "esdirk-accept-unconverged",
        "tbsjax/solve/_fused_kvaerno.py",
        "done = finite & (theta < 1.0) & ((eta * nrm <= self.kappa) | (nrm <= 1e-12))",
        "done = finite & (theta < 1.0)",
        REFERENCE,
        what="a stale Newton iterate accepted (stage accepted after one iteration)",
    ),
    Mutant(
        "esdirk-retry-keeps-stale-jacobian",
        "tbsjax/solve/_fused_kvaerno.py",
        "Jn = jacobian(t_i, Ys)",
        "Jn = J",
        REFERENCE,
        what="the stage retry re-uses the stale Jacobian",
    ),
    Mutant(
        "esdirk-never-refresh",
        "tbsjax/solve/_fused_kvaerno.py",
        "new_state = FusedState(f1, J, slow, eta, iters, n_jac, n_retry)",
        "new_state = FusedState(f1, J, jnp.zeros((), bool), eta, iters, n_jac, n_retry)",
        REFERENCE,
        what="a slow step never asks for a fresh Jacobian",
    ),
    Mutant(
        "esdirk-theta-carry",
        "tbsjax/solve/_fused_kvaerno.py",
        "theta = jnp.where(k == 0, 0.0, nrm / jnp.maximum(prev, _TINY))",
        "theta = jnp.where(k == 0, 0.0, prev / jnp.maximum(nrm, _TINY))",
        REFERENCE,
        what="contraction rate θ inverted",
    ),
    # --- pool / sweep --------------------------------------------------------------------
    Mutant(
        "pool-refill-twice",
        "tbsjax/solve/_pool.py",
        "return sl, out, jnp.minimum(nxt + 1, q)",
        "return sl, out, jnp.minimum(nxt, q)",
        SWEEP,
        what="a harvested slot refilled with the same queued member twice",
    ),
    Mutant(
        "pool-status-lost",
        "tbsjax/solve/_pool.py",
        "return jnp.where((m.result == SUCCESSFUL) & (m.tprev < t_end), MAX_STEPS_REACHED,",
        "return jnp.where((m.result == SUCCESSFUL) & (m.tprev < t_end), SUCCESSFUL,",
        SWEEP,
        what="a member out of step budget reported successful",
    ),
    Mutant(
        "sweep-status-zeroed",
        "tbsjax/sweeps/_chunk.py",
        '"status": raw.status,',
        '"status": 0 * raw.status,',
        SWEEP,
        what="the batch's status codes lost in the per-member figures",
    ),
    # --- observed channels and figures of merit ------------------------------------------
    *_channel_mutants(
        "alpha", 'out["alpha"] = q[2]\n    if "beta" in want:\n        out["beta"] = q[3]\n    ev', "q[2]"
    ),
    *_channel_mutants("y3_ddot", 'out["y3_ddot"] = a3[1]', "a3[1]"),
    *_channel_mutants("Md", 'out["Md"] = ev.Md', "ev.Md"),
    Mutant(
        "merit-delta-alpha-scale-1pc",
        "tbsjax/model/_observe.py",
        'out["delta_alpha"] = jnp.max(obs["alpha"], axis=-1) - jnp.min(obs["alpha"], axis=-1)',
        'out["delta_alpha"] = 1.01 * (jnp.max(obs["alpha"], axis=-1) - jnp.min(obs["alpha"], axis=-1))',
        OBSERVED,
        what="δ_α 1 % too large",
    ),
    Mutant(
        "merit-eta-md-sign",
        "tbsjax/model/_observe.py",
        'jnp.max(jnp.abs(obs["Md"] - obs["Md0"]), axis=-1)',
        'jnp.max(obs["Md"] - obs["Md0"], axis=-1)',
        OBSERVED,
        what="η_Md = max (M_d − M_d0): the deviation of one sign only",
    ),
    Mutant(
        "observe-Fa-scale-1pc",
        "tbsjax/model/_observe.py",
        'out[f"Fa_{i + 1}"] = c.force[2 * i] + c.force[2 * i + 1]',
        'out[f"Fa_{i + 1}"] = 1.01 * (c.force[2 * i] + c.force[2 * i + 1])',
        OBSERVED,
        what="roller groups' contact forces Fa_i 1 % too large",
    ),
    Mutant(
        "observe-Fy-sign",
        "tbsjax/model/_observe.py",
        "f_station = -c.force[:, None] * c.normal",
        "f_station = c.force[:, None] * c.normal",
        OBSERVED,
        what="Fy (and F1y, φ_i) from the force on the groove instead of on the shaft",
    ),
    Mutant(
        "observe-F1y-shift",
        "tbsjax/solve/_simulate.py",
        _FINISH_MASK,
        _shifted("F1y"),
        OBSERVED,
        what="F1y saved one sample late",
    ),
    # --- sensor chain --------------------------------------------------------------------
    Mutant(
        "lowpass-cutoff-as-rad-per-s",
        "identify/records/_sensors.py",
        "a = jnp.exp(-2.0 * jnp.pi * cutoff_hz * dt)",
        "a = jnp.exp(-cutoff_hz * dt)",
        CHAIN,
        what="low-pass cutoff in Hz used as rad/s (τ 2π× too long)",
    ),
    Mutant(
        "adc-window-shifted",
        "identify/records/_sensors.py",
        "offs = -dt * (oversample - 1 - jnp.arange(oversample)) / oversample",
        "offs = -dt * (oversample - jnp.arange(oversample)) / oversample",
        CHAIN,
        what="ADC points over [t_i − Δ, t_i) instead of (t_i − Δ, t_i]",
    ),
    Mutant(
        "adc-block-order",
        "identify/records/_sensors.py",
        "return x_fine.reshape(-1, oversample).mean(axis=1)",
        "return x_fine.reshape(oversample, -1).mean(axis=0)",
        CHAIN,
        what="ADC means over strided points instead of each sample's block",
    ),
    # --- identify ------------------------------------------------------------------------
    Mutant(
        "uncertainty-no-chi2-rule",
        "identify/analysis/_uncertainty.py",
        "if chi2_red > MAX_CHI2_REDUCED:",
        "if False and chi2_red > MAX_CHI2_REDUCED:",
        UNCERTAINTY,
        what="reduced-χ² rule deleted",
    ),
    Mutant(
        "uncertainty-no-energy-rule",
        "identify/analysis/_uncertainty.py",
        'if name == "mu" and abs(loss_1cm) < MIN_ENERGY_LOSS:',
        'if False and name == "mu" and abs(loss_1cm) < MIN_ENERGY_LOSS:',
        UNCERTAINTY,
        what="energy-loss rule deleted",
    ),
    Mutant(
        "uncertainty-no-condition-rule",
        "identify/analysis/_uncertainty.py",
        "if cond > MAX_CONDITION and weak[i] > 0.3:",
        "if False and cond > MAX_CONDITION and weak[i] > 0.3:",
        UNCERTAINTY,
        what="condition-number rule deleted",
    ),
    Mutant(
        "uncertainty-no-box-rule",
        "identify/analysis/_uncertainty.py",
        "at_bound = (np.asarray(z) <= C.Z_LOWER + 1e-6) | (np.asarray(z) >= C.Z_UPPER - 1e-6)",
        "at_bound = np.zeros(2, bool)",
        UNCERTAINTY,
        what="box-edge rule deleted",
    ),
    Mutant(
        "uncertainty-no-chi2-scale",
        "identify/analysis/_uncertainty.py",
        "scale = max(1.0, chi2_red)",
        "scale = 1.0",
        UNCERTAINTY,
        what="intervals not widened by the reduced χ²",
    ),
    Mutant(
        "loss-dissipation-coordinate-sign",
        "identify/coords.py",
        "mu = MU_REF * jnp.exp(z[1] + DISSIPATION_EXPONENT * z[0])",
        "mu = MU_REF * jnp.exp(z[1] - DISSIPATION_EXPONENT * z[0])",
        UNCERTAINTY,
        what="fit coordinate z → μ inconsistent with from_physical",
    ),
]


def apply(m: Mutant) -> str:
    """Write the mutant into its file; returns the original text (to restore)."""
    path = ROOT / m.path
    text = path.read_text()
    n = text.count(m.original)
    if n != 1:
        raise SystemExit(
            f"mutant {m.name}: snippet found {n} times in {m.path} (expected 1): "
            f"{m.original!r} — the code moved; update tools/mutants.py"
        )
    path.write_text(text.replace(m.original, m.replacement))
    return text


def run_tests(selection, marker: str, timeout: float):
    env = dict(os.environ)
    # one process (-n 0): -x then stops at the first failure, which names the killing test
    cmd = [
        sys.executable,
        "-m",
        "pytest",
        "-x",
        "-q",
        "-n",
        "0",
        "-p",
        "no:cacheprovider",
        "-m",
        marker,
        *selection,
    ]
    t0 = clock()
    try:
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)
        lines = (proc.stdout + proc.stderr).strip().splitlines()
        rc, tail = proc.returncode, lines[-1:]
        # the test that failed (-x: the first), from pytest's short summary
        failed = [
            ln.split()[1] for ln in lines if ln.startswith(("FAILED ", "ERROR ")) and len(ln.split()) > 1
        ]
    except subprocess.TimeoutExpired:
        rc, tail, failed = "timeout", ["timeout"], []
    return rc, clock() - t0, (tail[0] if tail else ""), (failed[0] if failed else "")


def verdict(rc) -> str:
    # 1: tests failed; 2/3: interrupted or internal error (an import broken by the mutant);
    # 5: nothing selected (a selection that no longer exists: not a kill)
    if rc == 0:
        return "survived"
    if rc == 5:
        raise SystemExit("a test selection matched nothing: update tools/mutants.py")
    return "killed" if rc != "timeout" else "timeout"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None, help="comma-separated mutant names")
    ap.add_argument("--list", action="store_true", help="print the mutants and exit")
    ap.add_argument("--no-stress", action="store_true", help="do not run stress tests for survivors")
    ap.add_argument(
        "--baseline", action="store_true", help="first run every selection on the unmutated code (must pass)"
    )
    ap.add_argument(
        "--timeout",
        type=float,
        default=300.0,
        help="seconds per pytest run (the slowest baseline selection takes ~100 s "
        "on a loaded 2-core CPU; a mutant that hangs a loop times out)",
    )
    ap.add_argument("--json", default=None, help="write the results here")
    args = ap.parse_args(argv)
    mutants = MUTANTS
    if args.only:
        names = args.only.split(",")
        unknown = set(names) - {m.name for m in MUTANTS}
        if unknown:
            raise SystemExit(f"--only: unknown mutants {sorted(unknown)}")
        mutants = [m for m in MUTANTS if m.name in names]
    if args.list:
        for m in mutants:
            print(f"{m.name:36s} {m.path:30s} {m.what}")
        return 0
    for m in mutants:  # every snippet must exist before anything runs
        if (ROOT / m.path).read_text().count(m.original) != 1:
            apply(m)  # raises with the message
    if args.baseline:
        sels = {tuple(m.tests) for m in mutants}
        for sel in sels:
            rc, dt, tail, _ = run_tests(list(sel), "not stress and not timing", args.timeout)
            print(f"baseline {dt:6.1f} s rc={rc} {' '.join(sel)[:90]} :: {tail}", flush=True)
            if rc != 0:
                raise SystemExit("baseline selection fails on unmutated code: fix that first")
    results = []
    t_all = clock()
    for m in mutants:
        original = apply(m)
        try:
            rc, dt, tail, test = run_tests(m.tests, "not stress and not timing", args.timeout)
            v, by = verdict(rc), "default"
            if v == "survived" and m.stress and not args.no_stress:
                rc, dt2, tail, test = run_tests(m.stress, "stress", args.timeout)
                v, by, dt = verdict(rc), "stress", dt + dt2
        finally:
            (ROOT / m.path).write_text(original)
        results.append(
            {
                "name": m.name,
                "file": m.path,
                "what": m.what,
                "verdict": v,
                "by": by,
                "test": test,
                "seconds": round(dt, 1),
                "tail": tail,
            }
        )
        print(f"{m.name:36s} {v:8s} ({by}, {dt:6.1f} s)  {test or tail[:70]}", flush=True)
    files = sorted({m.path for m in mutants})
    diff = subprocess.run(
        ["git", "diff", "--stat", "--", *files], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    killed = sum(r["verdict"] in ("killed", "timeout") for r in results)
    by_default = sum(r["verdict"] in ("killed", "timeout") and r["by"] == "default" for r in results)
    print(
        f"\n{killed}/{len(results)} killed ({by_default} by the default run, "
        f"{100 * by_default / len(results):.0f}%); survivors: "
        f"{', '.join(r['name'] for r in results if r['verdict'] == 'survived') or 'none'}; "
        f"{clock() - t_all:.0f} s"
    )
    print("git diff of the mutated files after restoring: " + (diff or "clean"))
    if args.json:
        Path(args.json).write_text(
            json.dumps(
                {"results": results, "killed": killed, "by_default": by_default, "diff_clean": not diff},
                indent=1,
            )
        )
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
