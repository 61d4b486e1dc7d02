"""`tbsjax report`: the paper's results section rerun with our model.

Figs 5–15 and the paper's eight claims; figures, claims.json and claims.md go to --out.
"""

from __future__ import annotations

from pathlib import Path

from .._errors import InputError


def add_parser(sub):
    p = sub.add_parser(
        "report",
        help="rerun the paper's §5 (Figs 5–15) and judge its claims",
        description="Run the model at the paper's conditions (r0 = 0.07 mm, 75 rpm; "
        "183 rpm for Fig. 14; 60–1500 rpm at 0.13 mm for Fig. 15) with the paper's "
        "μ = 2 and a damped μ = 3.5e7, at the default geometry and at a geometry tuned "
        "to put the sudden change at 113°; write PNG figures, claims.json and "
        "claims.md. The longest command: millions of Tsit5 steps at rtol = atol = 1e-7 "
        "(its cost is measured in docs/paper.md); --cache reuses the simulations.",
    )
    p.add_argument("--out", default="docs/paper", help="output folder (created; default docs/paper)")
    p.add_argument(
        "--quick",
        action="store_true",
        help="smoke run: 3 cycles, 360 samples, 3 speeds (same code, not the numbers)",
    )
    p.add_argument(
        "--cache",
        default=None,
        help="pickle file for the simulations: loaded if it exists (redraws figures and "
        "verdicts in seconds), else written after simulating",
    )
    return p


def run(args) -> int:
    from tbsjax.studies.paper import build_report

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: must be a folder, got the file {str(out)!r}")
    rep = build_report(out, quick=args.quick, cache=args.cache)
    for c in rep.claims:
        print(f"claim {c['claim']}: {c['verdict']}  [{c['judged_on']}]")
    return 0
