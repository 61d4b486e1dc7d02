"""Settled behaviour by shooting: sweep(steady='periodic').

The reference is the settling sweep (the pool, the same solver) after 30 revolutions:
at 0.07 mm, μ = 3.5e7 and 300-310 rpm the orbit's largest Floquet multiplier is
~0.25, so 30 revolutions leave 0.25^30 ≈ 1e-18 of the start's transient. Shooting must
give its figures to the solver's accuracy, call the members periodic, warm-start the
second from the first, and label a rattling member (360 rpm, where settling gives
different figures every revolution) 'not periodic' with a non-zero spread.

Compile budget (minutes on a loaded 2-core machine, so the solving tests are stress):
tbsjax.periodic_orbit's Newton for N = 1 with its default solver (shared with
tests/test_periodic.py), the observation solve, the 30-revolution pool."""

import csv

import numpy as np
import pytest

import tbsjax
from tbsjax.cli import main
from tbsjax.periodic import DEFAULT_SOLVER

MU_DAMPED = 3.5e7
GRID = {"clearance_mm": [0.07], "rpm": [300, 310, 360]}
KW = dict(solver=DEFAULT_SOLVER, samples=36)


@pytest.fixture(scope="module")
def base():
    return tbsjax.Params.paper(mu=MU_DAMPED)


@pytest.fixture(scope="module")
def shooting(base):
    return tbsjax.sweep(base, grid=GRID, steady="periodic", max_period=1, last=2, **KW)


@pytest.fixture(scope="module")
def settled(base):
    return tbsjax.sweep(base, grid=GRID, cycles=30, **KW)


@pytest.mark.stress
def test_periodic_members_equal_the_settled_reference(shooting, settled):
    st = shooting.steady
    assert list(st["label"]) == ["periodic", "periodic", "not periodic"]
    assert list(st["period"]) == [1, 1, 0]
    assert shooting.timing["warm_starts"] == 1  # 310 rpm from 300 rpm's orbit
    per = st["label"] == "periodic"
    np.testing.assert_allclose(shooting.delta_alpha[per], settled.delta_alpha[per], rtol=2e-5)
    np.testing.assert_allclose(shooting.eta_Md[per], settled.eta_Md[per], rtol=2e-5)
    # a stable period-1 orbit: contracting, and every observed revolution the same
    assert np.all((st["max_multiplier"][per] > 0.05) & (st["max_multiplier"][per] < 0.9))
    assert np.all(st["delta_alpha_spread"][per] < 1e-6 * shooting.delta_alpha[per])
    np.testing.assert_allclose(st["strobe_alpha"][per, 0], st["strobe_alpha"][per, 1], rtol=1e-6)
    # the rattling member: settled by simulation, its revolutions differ
    assert np.isnan(st["max_multiplier"][2]) and shooting.ok[2]
    assert st["delta_alpha_spread"][2] > 0.01 * shooting.delta_alpha[2]
    assert abs(shooting.delta_alpha[2] / settled.delta_alpha[2] - 1) < 0.5


@pytest.mark.stress
def test_cli_steady_periodic_writes_the_steady_column(tmp_path, shooting):
    out = tmp_path / "p.csv"
    assert (
        main(
            [
                "sweep",
                "--clearance-mm",
                "0.07",
                "--rpm",
                "300,310,360",
                "--mu",
                "3.5e7",
                "--solver",
                "Tsit5",
                "--rtol",
                "1e-6",
                "--atol",
                "1e-6",
                "--max-steps",
                "200000",
                "--samples",
                "36",
                "--steady",
                "periodic",
                "--max-period",
                "1",
                "--last",
                "2",
                "--quiet",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    with open(out) as fh:
        rows = list(csv.DictReader(fh))
    assert [r["steady"] for r in rows] == ["periodic", "periodic", "not periodic"]
    assert [int(r["period_rev"]) for r in rows] == [1, 1, 0]
    assert [float(r["eta_Md_Nm"]) for r in rows] == list(shooting.eta_Md)
    assert {
        "alpha_strobe_1_rad",
        "alpha_strobe_2_rad",
        "Md_dev_strobe_2_Nm",
        "max_abs_multiplier",
        "delta_alpha_spread_rad",
    } <= set(rows[0])
    assert not (tmp_path / "p.store").exists()


def test_steady_arguments_are_checked(base, tmp_path, capsys):
    with pytest.raises(tbsjax.InputError, match="^steady:"):
        tbsjax.sweep(base, grid={"rpm": [300, 310]}, steady="shooting")
    with pytest.raises(tbsjax.InputError, match="^solver: steady='periodic' needs an explicit"):
        tbsjax.sweep(base, grid={"rpm": [300, 310]}, steady="periodic")  # Kvaerno5
    with pytest.raises(tbsjax.InputError, match="^store: not available"):
        tbsjax.sweep(base, grid={"rpm": [300, 310]}, steady="periodic", store=tmp_path / "s", **KW)
    with pytest.raises(tbsjax.InputError, match="^along:"):
        tbsjax.sweep(base, grid={"rpm": [300, 310]}, steady="periodic", along="K", **KW)
    assert (
        main(
            [
                "sweep",
                "--rpm",
                "300,310",
                "--steady",
                "periodic",
                "--resume",
                "--out",
                str(tmp_path / "x.csv"),
            ]
        )
        == 2
    )
    assert "--resume: not available with --steady periodic" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_minimal_period_of_strobe_samples():
    """The label's period from the revolutions observed: a shot period-2 orbit whose
    revolutions coincide is period 1; a settled member whose samples repeat is periodic;
    a drifting one is not; too few revolutions keep the shot period."""
    from tbsjax.sweeps._steady import minimal_period, period_label

    a, b = 5e-3, 4e-3
    d = np.array([0.1, -0.2, 0.1, -0.2])
    assert minimal_period([a, b, a, b], d, 4, 1e-6, found=2) == 2
    assert minimal_period([a, a, a, a], [0.1] * 4, 4, 1e-6, found=2) == 1
    assert minimal_period([a, a * (1 + 1e-5), a, a], [0.1] * 4, 4, 1e-4) == 1  # settled
    assert minimal_period([a, a * (1 + 1e-3), a, a], [0.1] * 4, 4, 1e-4) == 0  # rattling
    assert minimal_period([a, b, a * 0.9, b * 1.1], d, 4, 1e-4) == 0
    assert minimal_period([a, b], d[:2], 4, 1e-6, found=3) == 3
    assert minimal_period([np.nan, a], d[:2], 4, 1e-6) == 0
    assert [period_label(n) for n in (0, 1, 2)] == ["not periodic", "periodic", "period-2"]
