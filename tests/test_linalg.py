"""hexfem.linalg, the one sparse direct solver: factorisations, inertia, errors, handles."""

from __future__ import annotations

import threading

import numpy as np
import pytest
import scipy.sparse as sp

from hexfem import linalg
from hexfem.errors import ConvergenceError, InputError, SingularSystemError

METHODS = ["splu"] + (["pardiso"] if linalg.pardiso_available() else [])
needs_pardiso = pytest.mark.skipif(not linalg.pardiso_available(), reason="pypardiso not installed")


def laplacian(n: int, shift: float = 0.0) -> sp.csr_matrix:
    """1-D Dirichlet Laplacian (positive definite) minus shift * I."""
    return sp.diags([-np.ones(n - 1), 2.0 * np.ones(n) - shift, -np.ones(n - 1)], [-1, 0, 1], format="csr")


@pytest.mark.parametrize("method", METHODS)
def test_factorisation_solves_vectors_and_blocks(method):
    a = laplacian(400)
    rng = np.random.default_rng(0)
    b = rng.standard_normal(400)
    B = rng.standard_normal((400, 3))
    with linalg.factorize(a, method=method) as f:
        assert f.method == method and f.n == 400 and f.negative == 0
        x, X = f.solve(b), f.solve(B)
    assert x.shape == (400,) and X.shape == (400, 3)
    assert np.abs(a @ x - b).max() < 1e-10 and np.abs(a @ X - B).max() < 1e-10
    assert f.closed
    with pytest.raises(RuntimeError, match="closed"):
        f.solve(b)


@pytest.mark.parametrize("method", METHODS)
def test_inertia_of_an_indefinite_matrix(method):
    # eigenvalues of the Laplacian are 2 - 2 cos(k pi / (n + 1)): a shift of 0.5 puts those
    # below it negative (Sylvester's law on the L D L^T pivots)
    n, shift = 300, 0.5
    a = laplacian(n, shift)
    expected = int(np.sum(np.linalg.eigvalsh(a.toarray()) < 0))
    with linalg.factorize(a, definite=False, method=method) as f:
        assert f.negative == expected > 0
        x = f.solve(np.ones(n))
    assert np.abs(a @ x - 1.0).max() < 1e-8
    assert linalg.negative_eigenvalues(a) == expected  # SuperLU below PARDISO_MIN_SIZE


@pytest.mark.parametrize("method", METHODS)
def test_singular_systems_raise_one_error_type(method):
    a = laplacian(50).tolil()
    a[7, :] = 0.0
    a[:, 7] = 0.0
    a = a.tocsr()
    a.eliminate_zeros()
    with pytest.raises(SingularSystemError, match="the test matrix is singular"):
        linalg.factorize(a, method=method, what="test matrix")
    # an input error (exit status 2 on the command line), not a convergence failure
    assert issubclass(SingularSystemError, InputError) and not issubclass(SingularSystemError, ConvergenceError)
    assert linalg.factor_solve(a, np.ones(50)) == (None, -1)


@needs_pardiso
def test_cholesky_refuses_an_indefinite_matrix():
    with pytest.raises(SingularSystemError, match="not positive definite"):
        linalg.factorize(laplacian(300, 0.5), method="pardiso")


def test_refinement_and_the_backward_error_limit():
    a = laplacian(200)
    b = np.ones(200)
    with linalg.factorize(a) as f:
        ref = linalg.solve_refined(f, a, b)
    assert ref.backward_error < 1e-15 and linalg.backward_ok(ref.backward_error)

    class Wrong:  # a "factorisation" whose solutions are off by 1 %
        what, method = "test matrix", "wrong"

        def solve(self, r):
            with linalg.factorize(a) as g:
                return 1.01 * g.solve(r) if r is b else 0.0 * r

    with pytest.raises(SingularSystemError, match=r"test matrix is singular to working precision .*check the supports"):
        linalg.solve_refined(Wrong(), a, b, hint="check the supports")
    ref = linalg.solve_refined(Wrong(), a, b, check=False)
    assert not linalg.backward_ok(ref.backward_error) and ref.backward_error > linalg.BACKWARD_LIMIT


@needs_pardiso
def test_pardiso_handles_are_independent():
    # two factorisations open at once, and several threads: each has its own fresh handle
    a, b = laplacian(3000), np.ones(3000)
    f1, f2 = linalg.factorize(a, method="pardiso"), linalg.factorize(2.0 * a, method="pardiso")
    x1, x2 = f1.solve(b), f2.solve(b)
    f1.close()
    f2.close()
    assert np.abs(x1 - 2.0 * x2).max() < 1e-9 * np.abs(x1).max()
    out = {}

    def work(k):
        with linalg.factorize((k + 1.0) * a, method="pardiso") as f:
            out[k] = (k + 1.0) * f.solve(b)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(np.abs(out[k] - x1).max() < 1e-9 * np.abs(x1).max() for k in range(4))


@needs_pardiso
def test_analysis_cache_keeps_the_ordering_of_one_pattern():
    a, b = laplacian(3000, 0.5), np.ones(3000)
    with linalg.AnalysisCache() as cache:
        f1 = linalg.factorize(a, definite=False, method="pardiso", cache=cache)
        x1 = f1.solve(b)
        f2 = linalg.factorize(2.0 * a, definite=False, method="pardiso", cache=cache)
        with pytest.raises(RuntimeError, match="superseded"):
            f1.solve(b)
        assert np.abs(x1 - 2.0 * f2.solve(b)).max() < 1e-9 * np.abs(x1).max()
        assert f2.negative == f1.negative > 0
        x, neg = linalg.factor_solve(a, b, cache=cache)
    assert neg == f1.negative and np.abs(x - x1).max() < 1e-9 * np.abs(x1).max()


@needs_pardiso
def test_cholesky_first_gives_the_same_inertia_and_keeps_both_analyses():
    # a positive definite and an indefinite matrix of one pattern through one cache: the
    # Cholesky-first path answers 0 negative eigenvalues where numpy's eigenvalues say so and
    # falls back to L D L^T (the count of eigenvalues below the shift, from numpy) elsewhere
    n = 2500
    rng = np.random.default_rng(1)
    b = rng.standard_normal(n)
    eig = 2.0 - 2.0 * np.cos(np.arange(1, n + 1) * np.pi / (n + 1))  # the Laplacian's, closed form
    with linalg.AnalysisCache() as cache:
        for shift in (0.0, 0.5, 0.0, 1e-3):
            a = laplacian(n, shift)
            x, neg = linalg.factor_solve(a, b, cache=cache, definite_first=True, refinement=0,
                                         upper=sp.triu(a, format="csr"))
            assert neg == int(np.sum(eig < shift))
            assert np.linalg.norm(a @ x - b) <= 1e-8 * np.linalg.norm(b)
            x_ldl, neg_ldl = linalg.factor_solve(a, b)
            assert neg_ldl == neg and np.abs(x - x_ldl).max() <= 1e-8 * np.abs(x_ldl).max()
        assert sorted(cache._handles) == [-2, 2]  # both analyses kept, none redone after a failed Cholesky
        assert all(h.pattern is not None for h in cache._handles.values())


@needs_pardiso
def test_refinement_steps_per_factorisation():
    # refinement=0 asks PARDISO for no correction solves (iparm(7) reports those made); the
    # default keeps MKL's two; both solve the definite Laplacian to its closed-form solution
    n = 3000
    a, b = laplacian(n), np.ones(n)
    exact = 0.5 * np.arange(1, n + 1) * (n + 1 - np.arange(1, n + 1))  # -u'' = 1, u(0) = u(n+1) = 0
    for refinement, steps in ((0, 0), (None, 2)):
        with linalg.factorize(a, method="pardiso", refinement=refinement) as f:
            x = f.solve(b)
            assert int(f._handle.solver.iparm[6]) == steps
        assert np.abs(x - exact).max() <= 1e-9 * exact.max()
    with linalg.factorize(a, method="pardiso") as f:  # per solve: an override that does not stay
        for refinement, steps in ((0, 0), (None, 2), (0, 0), (None, 2)):
            x = f.solve(b, refinement=refinement)
            assert int(f._handle.solver.iparm[6]) == steps
            assert np.abs(x - exact).max() <= 1e-9 * exact.max()


def test_solid_solve_of_a_singular_stiffness_is_an_input_error():
    # was a ConvergenceError (exit 1) with its own limit 1e-9; now the shell's error type
    from hexfem.fem.solid import _solve_spd

    k = laplacian(30).tolil()
    k[4, :] = 0.0
    k[:, 4] = 0.0
    k = k.tocsr()
    k.eliminate_zeros()
    with pytest.raises(SingularSystemError, match="stiffness matrix is singular.*mechanism"):
        _solve_spd(k, np.ones(30))


@needs_pardiso
def test_mkl_is_found_without_searching_the_environment():
    # a fresh process: pypardiso is told where MKL's runtime is (a pip-installed mkl's lib folder),
    # so neither of its solvers (at its import, and hexfem's) walks sys.prefix with a recursive glob
    code = (
        "import glob\n"
        "real = glob.glob\n"
        "def spy(*a, **k):\n"
        "    assert not k.get('recursive'), 'a recursive search for mkl_rt'\n"
        "    return real(*a, **k)\n"
        "glob.glob = spy\n"
        "from hexfem import linalg\n"
        "import os\n"
        "assert linalg.pardiso_available()\n"
        "print(os.environ['PYPARDISO_MKL_RT'])\n"
    )
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "PYPARDISO_MKL_RT"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    path = proc.stdout.strip()
    assert os.path.isfile(path) and "mkl_rt" in os.path.basename(path)
    assert os.path.realpath(path).startswith(os.path.realpath(sys.prefix))


@needs_pardiso
def test_one_thread_per_call_solves_the_same_and_restores_mkl(monkeypatch):
    # a 2-D Laplacian (5-point, n^2 unknowns): one thread must solve it as the default does, and
    # the calling thread's MKL setting is back to its own after every call; MKL itself reports
    # the thread count each PARDISO call ran with
    import pypardiso

    seen = []
    raw = pypardiso.PyPardisoSolver._call_pardiso

    def spy(self, a, b):
        seen.append(int(self.libmkl.mkl_get_max_threads()))
        return raw(self, a, b)

    monkeypatch.setattr(pypardiso.PyPardisoSolver, "_call_pardiso", spy)
    n = 60
    t = laplacian(n)
    a = sp.csr_matrix(sp.kron(sp.identity(n), t) + sp.kron(t, sp.identity(n)))
    b = np.random.default_rng(3).standard_normal(n * n)
    before = linalg._set_local_threads(0)  # 0: no local setting; returns the previous one
    assert before == 0
    with linalg.factorize(a, method="pardiso", threads=1) as one:
        x1 = one.solve(b)
        assert seen == [1, 1, 1]  # analysis, factorisation, solve on one thread
        assert linalg._set_local_threads(0) == 0  # restored after each call
    seen.clear()
    with linalg.factorize(a, method="pardiso") as all_:
        x2 = all_.solve(b)
        assert seen == [linalg._library().libmkl.mkl_get_max_threads()] * 3  # MKL's own setting
    assert np.abs(a @ x1 - b).max() < 1e-10
    assert np.abs(x1 - x2).max() < 1e-10 * np.abs(x2).max()
    for bad in (0, -2, 1.5, True):
        with pytest.raises(InputError, match=f"threads={bad!r} is not allowed"):
            linalg.factorize(a, method="pardiso", threads=bad)
