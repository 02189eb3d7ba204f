"""The numpy-only numerics of ``zvshape_ros.shaping._numeric`` against scipy (issue 11 §4).

Each replacement is checked on seeded random cases against the scipy routine it replaces
(the tests may import scipy; the library no longer does), with the tolerances stated in
each test, and against an independent reference where scipy's own error is the larger
(extended precision).  The last test runs the plan verb for every method in a fresh
interpreter and checks that scipy was never imported.
"""

import math
import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import scipy.signal

from zvshape_ros.errors import InputError
from zvshape_ros.shaping import Mode, _numeric, shapers, statespace

RNG_SEED = 20261217


# ---- brentq ------------------------------------------------------------------------

@pytest.mark.parametrize("xtol, rtol", [(1e-15, 1e-15), (1e-13, 1e-14), (2e-12, 4 * np.finfo(float).eps)])
def test_brentq_matches_scipy_on_random_brackets(xtol, rtol):
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(200):
        c, k, q = rng.uniform(-3, 3), rng.uniform(0.2, 8), rng.uniform(0, 1)

        def f(x, c=c, k=k, q=q):
            return math.tanh(k * (x - c)) + q * (x - c) ** 3 - 0.01 * q

        a, b = c - rng.uniform(0.3, 5), c + rng.uniform(0.3, 5)
        ours = _numeric.brentq(f, a, b, xtol=xtol, rtol=rtol)
        ref = scipy.optimize.brentq(f, a, b, xtol=xtol, rtol=rtol)
        # the same algorithm: the same iterates; at worst within the stopping tolerance
        assert abs(ours - ref) <= xtol + rtol * abs(ref)


def test_brentq_refuses_an_unbracketed_root_and_reports_no_convergence():
    with pytest.raises(ValueError, match="different signs"):
        _numeric.brentq(lambda x: x * x + 1.0, -1.0, 1.0)
    with pytest.raises(RuntimeError, match="no convergence in 2 iterations"):
        _numeric.brentq(lambda x: x ** 3 - 2.0, 0.0, 100.0, xtol=1e-15, maxiter=2)
    assert _numeric.brentq(lambda x: x - 1.0, 1.0, 3.0) == 1.0  # a root at an end


# ---- newton (in place of fsolve) -----------------------------------------------------

def test_newton_finds_the_root_fsolve_finds_on_random_systems():
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(100):
        n = int(rng.integers(1, 7))
        r = rng.uniform(-2, 2, n)
        A = rng.standard_normal((n, n)) + 3 * np.eye(n)
        C = 0.3 * rng.standard_normal((n, n))

        def F(x, A=A, C=C, r=r):
            d = x - r
            return A @ d + C @ np.sin(d) ** 2

        x0 = r + rng.uniform(-0.2, 0.2, n)
        ours, msg = _numeric.newton(F, x0, xtol=1e-14)
        ref = scipy.optimize.fsolve(F, x0, xtol=1e-14)
        assert np.max(np.abs(F(ours))) < 1e-12, msg
        np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-11)


def test_newton_reports_a_system_without_a_root():
    x, msg = _numeric.newton(lambda x: [x[0] ** 2 + 1.0], [0.5])
    assert not msg.startswith("converged"), msg
    assert "no decrease" in msg or "no convergence" in msg


def _fsolve_like_newton(fun, x0, xtol=1e-13, maxiter=100, max_step=math.inf):
    x, info, ier, msg = scipy.optimize.fsolve(fun, x0, full_output=True, xtol=xtol)
    return x, " ".join(str(msg).split())


def test_negative_zv_times_are_those_fsolve_gives(monkeypatch):
    zetas = np.linspace(0.0, 0.95, 39)
    ours = {(name, z): getattr(shapers, name)(Mode.from_damped(1.0, float(z))).times
            for name in ("zv_negative_kernel", "zv_negative_unity_kernel") for z in zetas
            if name == "zv_negative_kernel" or z <= 0.75}
    monkeypatch.setattr(shapers, "newton", _fsolve_like_newton)
    for (name, z), t in ours.items():
        ref = getattr(shapers, name)(Mode.from_damped(1.0, float(z))).times
        # periods; t2 and t3 close in with damping (0.4495 and 0.4495 at 0.95), where the
        # residual 1e-11 both must reach leaves ~1e-12 of freedom
        np.testing.assert_allclose(t, ref, rtol=0, atol=2e-12 if z <= 0.8 else 5e-12,
                                   err_msg=f"{name} zeta {z}")


def test_ei_solutions_are_those_fsolve_gives(monkeypatch):
    zetas = np.round(np.linspace(0.0, 0.6, 31) + 0.007, 6)[:-1]  # between the table's rows
    shapers._EI_TABLE.clear()
    try:
        ours = {z: shapers._ei_solution(float(z)) for z in zetas}
        assert len(shapers._EI_TABLE) == 31  # the continuation table reached zeta = 0.6
        table = list(shapers._EI_TABLE)
        monkeypatch.setattr(shapers, "newton", _fsolve_like_newton)
        shapers._EI_TABLE.clear()
        for z, (A, t) in ours.items():
            A_ref, t_ref = shapers._ei_solution(float(z))
            np.testing.assert_allclose(A, A_ref, rtol=0, atol=1e-13, err_msg=f"zeta {z}")
            np.testing.assert_allclose(t, t_ref, rtol=0, atol=1e-13, err_msg=f"zeta {z}")
        for (z, x), (z_ref, x_ref) in zip(table, shapers._EI_TABLE):
            assert z == z_ref
            np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-13)
    finally:
        shapers._EI_TABLE.clear()  # rebuilt by whichever solver is in place on next use


def test_a_failed_negative_zv_solve_names_the_solver_and_its_residual(monkeypatch):
    monkeypatch.setattr(shapers, "newton", lambda fun, x0, **kw: (np.asarray(x0, float), "stub"))
    with pytest.raises(InputError, match=r"zeta = 0.3: must be a damping ratio the negative "
                       r"shaper can be solved for \(Newton iteration: stub, residual "):
        shapers.zv_negative_kernel(Mode(1.0, 0.3))


# ---- first_order (in place of lfilter) -----------------------------------------------

def _random_filter_case(rng, i):
    n = int(rng.integers(1, 60000)) if i % 4 else int(rng.integers(1, 200))
    r = 1.0 - 10.0 ** rng.uniform(-6, 0)
    complex_case = i % 2 == 1
    lam = r * np.exp(1j * rng.uniform(-np.pi, np.pi)) if complex_case else r
    x = rng.standard_normal(n) if i % 3 else np.cumsum(rng.standard_normal(n))
    b0, b1, zi = (complex(*rng.standard_normal(2)) for _ in range(3))
    if not complex_case:
        b0, b1, zi = b0.real, b1.real, zi.real
    return b0, b1, lam, x, zi


def test_first_order_matches_lfilter_on_random_cases():
    rng = np.random.default_rng(RNG_SEED)
    for i in range(120):
        b0, b1, lam, x, zi = _random_filter_case(rng, i)
        ours = _numeric.first_order(b0, b1, lam, x, zi)
        ref = scipy.signal.lfilter([b0, b1], [1.0, -lam], x, zi=[zi])[0]
        assert ours.dtype == ref.dtype and ours.shape == ref.shape
        err = np.max(np.abs(ours - ref)) / np.max(np.abs(ref))
        assert err < 2e-13, (i, len(x), lam, err)


def test_first_order_against_an_extended_precision_recursion():
    # independent of scipy: the recursion itself in long double (x86: 64-bit mantissa)
    rng = np.random.default_rng(RNG_SEED + 1)
    for i in (1, 2, 5, 7):
        b0, b1, lam, x, zi = _random_filter_case(rng, i)
        x = x[:8000]
        ext = np.clongdouble if isinstance(lam, complex) else np.longdouble
        y = np.zeros(len(x), dtype=ext)
        prev, xprev = ext(0), ext(0)
        for k, xk in enumerate(x.astype(ext)):
            prev = ext(b0) * xk + ext(b1) * xprev + (ext(lam) * prev if k else ext(zi))
            y[k], xprev = prev, xk
        ours = _numeric.first_order(b0, b1, lam, x, zi)
        err = float(np.max(np.abs(ours - y)) / np.max(np.abs(y)))
        assert err < 1e-13, (i, err)


def test_first_order_of_short_and_empty_inputs():
    assert _numeric.first_order(1.0, 0.0, 0.5, np.zeros(0)).shape == (0,)
    np.testing.assert_array_equal(_numeric.first_order(2.0, 1.0, 0.5, np.array([1.0])), [2.0])
    y = _numeric.first_order(1.0, 1.0, 0.5, np.arange(5.0), zi=1.0)
    np.testing.assert_allclose(y, scipy.signal.lfilter([1.0, 1.0], [1.0, -0.5], np.arange(5.0),
                                                       zi=[1.0])[0], rtol=1e-15)


# ---- expm ----------------------------------------------------------------------------

def _expm_extended(A):
    """e^A by scaling, 30 Taylor terms and squaring in long double (an independent check)."""
    L = A.astype(np.clongdouble if np.iscomplexobj(A) else np.longdouble)
    norm = float(np.max(np.sum(np.abs(A), axis=0)))
    s = max(0, int(np.ceil(np.log2(max(norm, 1e-300)))) + 8)
    X = L / (2 ** s)
    E = T = np.eye(len(A), dtype=L.dtype)
    for k in range(1, 30):
        T = T @ X / k
        E = E + T
    for _ in range(s):
        E = E @ E
    return E


def _random_matrix(rng, i):
    n = int(rng.integers(1, 12))
    A = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-4, 1.3)
    if i % 3 == 0:
        A = np.tril(A)
    if i % 5 == 0:
        A = A + 1j * rng.standard_normal((n, n))
    return A


def test_expm_matches_scipy_and_an_extended_precision_series():
    rng = np.random.default_rng(RNG_SEED)
    for i in range(200):
        A = _random_matrix(rng, i)
        ours = _numeric.expm(A)
        ref = scipy.linalg.expm(A)
        scale = np.max(np.abs(ref))
        # scipy's own error reaches ~2e-13 on these (norms up to ~40); ours ~3e-14
        assert np.max(np.abs(ours - ref)) / scale < 1e-12, i
        ext = _expm_extended(A)
        assert float(np.max(np.abs(ours - ext)) / np.max(np.abs(ext))) < 1e-13, i


def test_expm_of_stacks_defective_and_trivial_matrices():
    rng = np.random.default_rng(RNG_SEED)
    stack = rng.standard_normal((7, 3, 5, 5)) * 2.0
    np.testing.assert_allclose(_numeric.expm(stack), scipy.linalg.expm(stack), rtol=1e-12, atol=1e-12)
    # a 6 x 6 Jordan block: e^J = e^-2 (t^k / k!) below the diagonal (eigenvectors fail here)
    J = -2.0 * np.eye(6) + np.diag(np.ones(5), -1)
    exact = np.array([[math.exp(-2.0) / math.factorial(i - j) if i >= j else 0.0 for j in range(6)]
                      for i in range(6)])
    np.testing.assert_allclose(_numeric.expm(J), exact, rtol=1e-14, atol=1e-18)
    assert _numeric.expm(np.zeros((4, 0, 0))).shape == (4, 0, 0)
    np.testing.assert_array_equal(_numeric.expm(np.zeros((3, 3))), np.eye(3))


def test_expm_of_the_state_space_realisations_matches_scipy():
    # the matrices sample() exponentiates: cascades of the proposed designs, with integrators
    from zvshape_ros.shaping.shapers import build_kernel

    cases = [("proposed", [Mode(1.42, 0.15)]), ("proposed_robust", [Mode(0.7, 0.3)]),
             ("proposed", [Mode(1.42, 0.15), Mode(3.1, 0.05)]), ("proposed_i", [Mode(1.0, 0.5)])]
    for method, modes in cases:
        kernel = build_kernel(method, modes)
        sys_ = statespace.Realisation(kernel.cascade, integrators=2)
        for h in (1e-3, 0.05, float(kernel.length)):
            ours, ref = _numeric.expm(sys_.A * h), scipy.linalg.expm(sys_.A * h)
            np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-13 * np.max(np.abs(ref)),
                                       err_msg=f"{method} h {h}")


# ---- the plan verb imports no scipy --------------------------------------------------

PLANS = [["--method", m, "--distance", "0.16", "--duration", "2.5", "--mode", "1.42", "0.15",
          "--freq-kind", "damped"] for m in ("proposed", "proposed_robust", "zv", "zvd", "ei",
                                             "zv_negative", "zv_negative_unity", "oat", "unshaped")]
PLANS += [["--method", "proposed", "--distance", "0.16", "--duration", "2.5", "--mode", "1.42",
           "0.15", "--mode", "3.1", "0.05"],  # two modes
          ["--method", "zvd", "--base", "versine", "--unshaped", "trapezium", "--use",
           "displacement", "--distance", "0.05", "--duration", "3", "--mode", "1.0", "0.1",
           "--max-acceleration", "1000"],  # it steps the velocity: past the shaper's 20 m/s^2
          ["--method", "proposed", "--use", "acceleration", "--distance", "0.16",
           "--velocity-change", "0.2", "--mode", "1.42", "0.15"]]  # the Fig. 6 design (brentq)

CHILD = """import contextlib, io, sys
from zvshape_ros.cli import main
codes = []
for argv in {plans!r}:
    with contextlib.redirect_stdout(io.StringIO()) as out:
        codes.append(main(["plan"] + argv))
    assert "final_position" in out.getvalue(), argv
print("codes", codes)
print("scipy", sorted(m for m in sys.modules if m == "scipy" or m.startswith("scipy.")))
"""


def test_the_plan_verb_imports_no_scipy_for_any_method():
    env = dict(os.environ)
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    out = subprocess.run([sys.executable, "-c", CHILD.format(plans=PLANS)], env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = dict(line.split(" ", 1) for line in out.stdout.strip().splitlines())
    assert lines["codes"] == str([0] * len(PLANS)), out.stderr[-2000:]
    assert lines["scipy"] == "[]", lines["scipy"]
