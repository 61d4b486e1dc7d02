"""tbsjax as a library beside a user's own code: importing it changes nothing global, a
user's diffrax solve still raises, 64-bit mode is checked, compiled solves carry no host
callback (so JAX's persistent cache keeps them), and installing it beside pre-commit
leaves both packages working (packaging marker: builds the wheel, needs PyPI).

The import checks run in fresh subprocesses (this process's conftest has configured JAX).
"""

import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import jax
import pytest

from tbsjax.solve import solve_cycles

ROOT = Path(__file__).resolve().parents[1]


def _python(code: str, timeout: int = 600) -> str:
    """Run `code` in a fresh interpreter, as a user's program would run: outside the source
    tree (run from the repository root, `import tbsjax` would find the source folder, where
    `tbsjax.identify` exists only through the installed package mapping)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("EQX_", "JAX_", "MPL"))}
    res = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=tempfile.gettempdir(),
    )
    assert res.returncode == 0, res.stdout + res.stderr
    return res.stdout


def test_import_changes_no_global_state():
    """jax config, the environment and a chosen matplotlib backend are as before after
    importing every tbsjax module a user might."""
    out = _python("""
        import os, matplotlib
        matplotlib.use("svg")
        import jax
        keys = ("jax_enable_x64", "jax_compilation_cache_dir",
                "jax_persistent_cache_min_compile_time_secs")
        before = {k: getattr(jax.config, k) for k in keys}
        env = dict(os.environ)
        import tbsjax, tbsjax.io, tbsjax.identify, tbsjax.studies.paper, tbsjax.sweeps
        import equinox._errors as e
        after = {k: getattr(jax.config, k) for k in keys}
        assert after == before, (before, after)
        assert dict(os.environ) == env, set(os.environ.items()) ^ set(env.items())
        assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
        assert e.EQX_ON_ERROR == "raise"
        print("clean", before["jax_enable_x64"])
    """)
    assert out.split() == ["clean", "False"]


def test_identify_and_studies_import_from_the_checkouts_root_without_an_editable_mapping():
    """Python started in the checkout's root finds the source folder tbsjax/ before an
    install; with a plain `pip install .` nothing mapped tbsjax.identify to identify/ and
    `import tbsjax.identify` failed there. The editable install's finder (this
    environment's) is dropped here, as a plain install has none; the checkout's root joins
    tbsjax's search path instead, and only tbsjax's own submodules stay in tbsjax/."""
    code = textwrap.dedent("""
        import sys
        sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in getattr(f, "__module__", "")]
        import tbsjax, tbsjax.identify, tbsjax.studies, tbsjax.identify.cli
        print(tbsjax.__file__, tbsjax.identify.__file__, tbsjax.studies.__file__, len(tbsjax.__path__))
    """)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("EQX_", "JAX_", "MPL"))}
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env, cwd=ROOT
    )
    assert res.returncode == 0, res.stdout + res.stderr
    assert res.stdout.split() == [
        str(ROOT / "tbsjax" / "__init__.py"),
        str(ROOT / "identify" / "__init__.py"),
        str(ROOT / "studies" / "__init__.py"),
        "2",
    ]


def test_user_throw_true_still_raises_after_tbsjax():
    """The check: after `import tbsjax` and after a tbsjax solve has traced and
    run in the same process, a user's diffeqsolve(max_steps=4, throw=True) raises."""
    out = _python("""
        import diffrax, jax.numpy as jnp
        import tbsjax

        def user_solve():
            return diffrax.diffeqsolve(diffrax.ODETerm(lambda t, y, a: -y), diffrax.Tsit5(),
                                       0.0, 10.0, 0.01, jnp.ones(2), max_steps=4, throw=True)

        def raises():
            try:
                user_solve().ys.block_until_ready()
            except Exception as err:
                return "maximum number of solver steps" in str(err)
            return False

        assert raises(), "after import"
        tbsjax.configure()
        tr = tbsjax.simulate(tbsjax.Params.paper(mu=3.5e7), cycles=1, samples=30,
                             solver=tbsjax.SolverConfig(name="Tsit5", rtol=1e-5, atol=1e-5))
        assert tr.solver.steps > 0
        assert raises(), "after a tbsjax solve"
        print("raises")
    """)
    assert out.strip() == "raises"


def test_x64_off_is_an_input_error_naming_the_flag():
    out = _python("""
        import tbsjax
        try:
            tbsjax.Params.paper()
        except tbsjax.InputError as err:
            print(str(err).splitlines()[0])
    """)
    assert out.startswith("jax_enable_x64:") and "configure()" in out


@pytest.mark.parametrize("adjoint", ["forward", "recursive"])
def test_compiled_solve_has_no_host_callback(damped_params, adjoint):
    """The default solve lowers without a host callback (equinox's checks as NaN while it
    traces), so JAX's persistent cache can keep it; the check is not blind: a
    throw=True diffrax solve traced in the same way has one."""
    import diffrax
    import jax.numpy as jnp

    text = (
        jax.jit(lambda p: solve_cycles(p, 1.0, samples=30, adjoint=adjoint).merit)
        .lower(damped_params)
        .as_text()
    )
    assert "callback" not in text.lower()
    user = (
        jax.jit(
            lambda y: (
                diffrax.diffeqsolve(
                    diffrax.ODETerm(lambda t, y, a: -2.0 * y),
                    diffrax.Kvaerno5(),
                    0.0,
                    1.0,
                    0.1,
                    y,
                    stepsize_controller=diffrax.PIDController(rtol=1e-6, atol=1e-6),
                    throw=True,
                ).ys
            )
        )
        .lower(jnp.ones(2))
        .as_text()
    )
    assert "callback" in user.lower()


@pytest.mark.stress
def test_default_solve_is_written_to_the_persistent_cache(tmp_path):
    """The point of no host callback: compiling the default solve in a fresh process with
    an empty cache folder leaves entries there (JAX skips executables with callbacks)."""
    cache = tmp_path / "cache"
    out = _python(f"""
        import jax, tbsjax
        tbsjax.configure(cache_dir={str(cache)!r})
        p = tbsjax.Params.paper(mu=3.5e7)
        jax.jit(lambda p: tbsjax.solve_cycles(p, 1.0, samples=30, adjoint="forward").merit) \\
            .lower(p).compile()
        print("compiled")
    """)
    assert out.strip() == "compiled"
    assert any(cache.rglob("*")), "nothing written to the persistent compilation cache"


# --- packaging: pip install . beside pre-commit ----------------------------------------------


@pytest.mark.packaging
def test_install_beside_pre_commit_keeps_both(tmp_path):
    """Our wheel and PyPI's pre-commit + identify installed into one folder (pip --no-deps
    --target; this environment supplies jax and the rest, the folder comes first on
    PYTHONPATH): pre-commit's `identify-cli` and `import identify.identify` work, and so
    do `import tbsjax.identify` and our `identify` command, all from that folder."""
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels), str(ROOT)],
        check=True,
        timeout=600,
    )
    ours = sorted(wheels.glob("tbsjax-*.whl"))
    assert len(ours) == 1
    import zipfile

    tops = {n.split("/")[0] for n in zipfile.ZipFile(ours[0]).namelist()}
    assert "identify" not in tops and "tbsjax" in tops, tops  # nothing top-level to clash
    # --target, not --prefix: pip --prefix uninstalls what this environment already has
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--target",
            str(target),
            str(ours[0]),
            "pre-commit",
            "identify",
        ],
        check=True,
        timeout=600,
    )
    bin_ = target / "bin"
    env = {k: v for k, v in os.environ.items() if k != "VIRTUAL_ENV"}
    env["PYTHONPATH"] = str(target)  # before this environment's site-packages
    py = sys.executable
    probe = tmp_path / "probe.py"
    probe.write_text("print(1)\n")
    res = subprocess.run(
        [str(py), str(bin_ / "identify-cli"), str(probe)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert res.returncode == 0 and "python" in res.stdout, res.stdout + res.stderr
    # an install's tbsjax/ holds identify/: PyPI's identify beside it is never on its path
    code = (
        "import identify.identify as pi, tbsjax, tbsjax.identify as ti, sys; "
        f"assert tbsjax.__file__.startswith({str(target)!r}), tbsjax.__file__; "
        f"assert pi.__file__.startswith({str(target)!r}), pi.__file__; "
        "assert len(tbsjax.__path__) == 1, tbsjax.__path__; "
        f"assert ti.__file__.startswith({str(target / 'tbsjax')!r}), ti.__file__; "
        "print('python' in pi.tags_from_path(sys.argv[1]), ti.__name__)"
    )
    res = subprocess.run(
        [str(py), "-c", code, str(probe)], capture_output=True, text=True, env=env, timeout=300, cwd=tmp_path
    )
    assert res.returncode == 0 and res.stdout.split() == ["True", "tbsjax.identify"], res.stdout + res.stderr
    res = subprocess.run(
        [str(py), str(bin_ / "identify"), "--help"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        cwd=tmp_path,
    )
    assert res.returncode == 0 and "fit" in res.stdout, res.stdout + res.stderr
