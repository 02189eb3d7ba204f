"""The closed-form evaluation of K ⊗ u_a^(k) against the Gauss-quadrature path (oracle)."""

import numpy as np
import pytest

from zvshape_ros.errors import InputError
from zvshape_ros.shaping import Mode, build_kernel, design_move
from zvshape_ros.shaping import closedform, design, evaluation, localform, quadrature, statespace
from zvshape_ros.shaping.kernels import BASES
from zvshape_ros.shaping.unshaped import UNSHAPED, make_unshaped

TWO_MODES = (Mode(1.0, 0.1), Mode(2.7, 0.05))
MODESETS = [(Mode(1.0, 0.2),), (Mode(1.3, 0.0),), TWO_MODES]
# The quadrature oracle (8 x 12 nodes per piece) is itself at rounding level for k = 0 only:
# for k >= 1 the large u_a^(k) cancel inside its sums (checked against 40-digit mpmath, the
# closed form was the accurate one, <= 2e-14, where the two differed).
ORACLE_TOL = {0: 1e-12, 1: 2e-11, 2: 2e-10}


# (method, modes, base) -> the unshaped commands for which the closed form declines at every
# t_a and order tested (its rounding amplification is too large): there is nothing to compare
# with the oracle, so they are not cases below. The design samples them with the state-space
# cascade (test_state_space_matches_quadrature); test_closed_form_still_declines checks that
# they still decline (if one no longer does, make it a case again).
DECLINED = {  # closedform.closed_form: the one-sided form, then the local pieces
    ("proposed", TWO_MODES, "trapezium"): ("versine", "double_harmonic"),
    ("proposed_robust", TWO_MODES, "pulse"): ("versine", "double_harmonic"),
}
DECLINED_LOCAL = {  # localform.closed_form_local on its own
    ("proposed", TWO_MODES, "trapezium"): UNSHAPED,
    ("proposed_robust", TWO_MODES, "pulse"): UNSHAPED,
    ("proposed_robust", (Mode(1.42, 0.6),), "double_harmonic"): UNSHAPED,
}
TAS, TAS_LOCAL = (0.3, 0.98, 2.5), (0.05, 0.98)  # [s] t_a of the unshaped command


def _id(method, modes, base, unshaped):
    return f"{method}-{'+'.join(f'{x.f0}/{x.zeta}' for x in modes)}-{base}-{unshaped}"


# Every combination except the robust two-mode designs on non-pulse bases (their kernels
# have 64-256 impulses, slow for the oracle, and the robust two-mode pulse case covers the
# same code path) and the DECLINED ones.
CASES = [pytest.param(method, modes, base, unshaped, id=_id(method, modes, base, unshaped))
         for method in ("proposed", "proposed_undamped", "proposed_robust")
         for modes in MODESETS for base in BASES for unshaped in UNSHAPED
         if not (method == "proposed_robust" and len(modes) > 1 and base != "pulse")
         and unshaped not in DECLINED.get((method, modes, base), ())]


def checked_against_oracle(K, unshaped, tas, make_form):
    """For each t_a and derivative order k with a form, assert ``make_form(K, ua, k)``
    against the quadrature oracle; return [(ua, k, t, closed-form values)], one per
    comparison made (at least one: a case where no order has a form checks nothing)."""
    compared = list(_against_oracle(K, unshaped, tas, make_form))
    assert compared, "no t_a and order had a form: nothing was compared"
    return compared


def _against_oracle(K, unshaped, tas, make_form):
    for ta in tas:
        ua = make_unshaped(unshaped, ta)
        t = np.linspace(-0.05, K.length + ta + 0.1, 301)
        for k in range(3):
            try:
                ua.impulses(k)
            except InputError:
                continue
            form = make_form(K, ua, k)
            if form is None:  # ill-conditioned for the closed form: quadrature is used
                continue
            fast = evaluation.shape_derivative(K, ua, k, t, form=form)
            slow = evaluation.shape_derivative_quadrature(K, ua, k, t, sub=8)
            scale = np.max(np.abs(slow))
            assert np.max(np.abs(fast - slow)) <= ORACLE_TOL[k] * scale, (ta, k, form.amplification)
            yield ua, k, t, fast


@pytest.mark.slow
@pytest.mark.parametrize("method, modes, base, unshaped", CASES)
def test_closed_form_matches_quadrature(method, modes, base, unshaped):
    K = build_kernel(method, modes, base)
    for ua, k, t, fast in checked_against_oracle(K, unshaped, TAS, closedform.closed_form):
        assert np.array_equal(evaluation.shape_derivative(K, ua, k, t), fast)


def test_closed_form_used_for_the_benchmark_case():
    K = build_kernel("proposed", (Mode(1.0, 0.2),), "pulse")
    ua = make_unshaped("versine", 2.0 - K.length)
    assert all(closedform.closed_form(K, ua, k) is not None for k in range(3))


def test_near_equal_rates_fall_back_to_quadrature():
    # decay 2 pi 1e-7 against the pulse's rate 0: partial fractions would divide by ~6e-7
    K = build_kernel("proposed", (Mode(1.0, 1e-7),), "pulse")
    ua = make_unshaped("pulse", 1.0)
    assert closedform.closed_form(K, ua, 0) is None
    t = np.linspace(0, 2.2, 301)
    assert np.array_equal(evaluation.shape_derivative(K, ua, 0, t),
                          evaluation.shape_derivative_quadrature(K, ua, 0, t))


def test_ill_conditioned_sum_falls_back_to_quadrature():
    # robust, two modes, trapezium base: the one-sided copies cancel by ~1e15
    K = build_kernel("proposed_robust", (Mode(1.0, 0.1), Mode(2.7, 0.05)), "trapezium")
    assert closedform.closed_form(K, make_unshaped("trapezium", 0.05), 0) is None


# A pulse as displacement is refused (a position pulse jumps; test_shaping_limits checks the
# message): there is no design to compare.
DESIGN_CASES = [pytest.param(method, use, unshaped, id=f"{unshaped}-{use}-{method}")
                for unshaped in ("versine", "trapezium", "pulse")
                for use in ("velocity", "acceleration", "displacement")
                for method in ("proposed", "proposed_i", "proposed_robust", "proposed_undamped")
                if not (use == "displacement" and unshaped == "pulse")]


@pytest.mark.slow
@pytest.mark.parametrize("method, use, unshaped", DESIGN_CASES)
def test_design_move_same_as_quadrature(monkeypatch, method, use, unshaped):
    modes = Mode(1.0, 0.2) if method in ("proposed_i", "proposed_robust") else (Mode(1.0, 0.2), Mode(2.3, 0.1))
    assert_same_as_quadrature(monkeypatch, method, unshaped=unshaped, use=use, modes=modes,
                              duration=3.0)


def assert_same_as_quadrature(monkeypatch, method, **kw):
    """design_move with the closed form equals the one with the quadrature only, and the
    one with the state-space sampler (the fallback where the closed form declines)."""
    fast = design_move(method, **kw)
    monkeypatch.setattr(closedform, "closed_form", lambda *a: None)
    cascade = design_move(method, **kw)
    monkeypatch.setattr(design, "USE_STATE_SPACE", False)
    slow = design_move(method, **kw)
    for other in (slow, cascade):
        for name in ("position", "velocity", "acceleration"):
            a, b = getattr(fast, name), getattr(other, name)
            assert np.max(np.abs(a - b)) <= 1e-11 * np.max(np.abs(b)), name
        assert fast.amplitude == pytest.approx(other.amplitude, rel=1e-13)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["proposed", "proposed_i", "proposed_robust"])
@pytest.mark.parametrize("unshaped", UNSHAPED)
@pytest.mark.parametrize("zeta", [0.0, 0.05, 0.3])
def test_shape_forms_derivatives_and_integrals(method, unshaped, zeta):
    """Derived (k >= 1) and integrated forms of the whole shape against direct evaluation."""
    from zvshape_ros.shaping.design import _Shape

    rec = __import__("zvshape_ros.shaping.shapers", fromlist=["METHODS"]).METHODS[method]
    m = Mode(1.1, zeta)
    K = build_kernel(method, (m,))
    sh = _Shape(K, make_unshaped(unshaped, 0.7), m.decay if rec.input_i else 0.0)
    t = np.arange(int(sh.length * 1000) + 2) / 1000.0
    compared = []
    for k in range(3):
        try:
            f = sh.form(k)
        except InputError:
            continue
        if f is None:
            continue
        direct = sum(np.asarray(__import__("math").comb(k, i) * (-sh.a) ** (k - i)
                                * evaluation.shape_derivative_quadrature(K, sh.ua, i, t, sub=8))
                     for i in range(k + 1)) * np.exp(-sh.a * t)
        if k == 0:  # the oracle itself against a third way: the state-space cascade on the grid
            cascade = statespace.sample(K, sh.ua, 0, 1000.0, t.size - 1) * np.exp(-sh.a * t)
            assert np.max(np.abs(direct - cascade)) <= 10 * ORACLE_TOL[0] * np.max(np.abs(direct))
        assert np.max(np.abs(f(t) - direct)) <= ORACLE_TOL[k] * np.max(np.abs(direct)), k
        compared.append(k)
    assert 0 in compared, compared  # the shape itself always has a form here
    vp = sh.running_integrals(t)
    if vp is not None:
        v, p = quadrature.cumulative_integrals(lambda x: evaluation.shape_derivative_quadrature(K, sh.ua, 0, x, sub=8)
                                         * np.exp(-sh.a * x), sh.breakpoints, t)
        assert np.max(np.abs(vp[0] - v)) <= 1e-12 * np.max(np.abs(v))
        assert np.max(np.abs(vp[1] - p)) <= 1e-12 * np.max(np.abs(p))


def test_integral_refuses_rates_near_zero():
    # input i with zeta = 1e-4: the shape's rates are -a and -a + j w, a = 6.9e-4
    from zvshape_ros.shaping.design import _Shape

    m = Mode(1.1, 1e-4)
    sh = _Shape(build_kernel("proposed_i", (m,)), make_unshaped("versine", 1.0), m.decay)
    assert sh.form(0) is not None and sh.form(0).integral() is None
    assert sh.running_integrals(np.linspace(0, 1.5, 11)) is None



# The 2 s designs at f_d = 1.42 Hz that the one-sided form rejects (amplification 3e3 - 6e6:
# partial fractions of the slow decay against rate 0, one-sided trapezium copies cancelling
# over the support) and that used to take the per-sample quadrature.
LOCAL_CASES = ([("proposed", "trapezium", z) for z in (0.01, 0.05)]
               + [("proposed_robust", "trapezium", z) for z in (0.01, 0.05, 0.1, 0.2)]
               + [("proposed_robust", u, 0.01) for u in ("versine", "double_harmonic")])


@pytest.mark.parametrize("method, unshaped, zeta", LOCAL_CASES)
def test_formerly_ill_conditioned_cases_get_a_closed_form(monkeypatch, method, unshaped, zeta):
    K = build_kernel(method, (Mode.from_damped(1.42, zeta),))
    ua = make_unshaped(unshaped, 2.2 - K.length)
    t = np.linspace(-0.05, K.length + ua.ta + 0.1, 301)
    for k in range(3):
        form = closedform.closed_form(K, ua, k)
        assert form is not None, k
        fast = evaluation.shape_derivative(K, ua, k, t, form=form)
        slow = evaluation.shape_derivative_quadrature(K, ua, k, t, sub=8)
        assert np.max(np.abs(fast - slow)) <= ORACLE_TOL[k] * np.max(np.abs(slow)), (k, form.amplification)
    # k = 0 is one the one-sided form alone rejects: the local pieces are what is used
    monkeypatch.setattr(closedform, "closed_form_local", lambda *a: None)
    assert closedform.closed_form(K, ua, 0) is None


@pytest.mark.slow
@pytest.mark.parametrize("method, unshaped, zeta", LOCAL_CASES)
def test_formerly_ill_conditioned_design_move_same_as_quadrature(monkeypatch, method, unshaped, zeta):
    assert_same_as_quadrature(monkeypatch, method, unshaped=unshaped, distance=0.3, duration=2.2,
                              modes=Mode.from_damped(1.42, zeta))


# The local-piece form on its own (not only where it is the fallback), against the oracle.
LOCAL_DIRECT = [pytest.param(method, modes, base, unshaped, id=_id(method, modes, base, unshaped))
                for method in ("proposed", "proposed_undamped", "proposed_robust")
                for modes in MODESETS + [(Mode(1.0, 0.01),), (Mode(1.42, 0.6),)]
                for base in BASES for unshaped in UNSHAPED
                if not (method == "proposed_robust" and len(modes) > 1 and base != "pulse")
                and unshaped not in DECLINED_LOCAL.get((method, modes, base), ())]


@pytest.mark.slow
@pytest.mark.parametrize("method, modes, base, unshaped", LOCAL_DIRECT)
def test_local_form_matches_quadrature(method, modes, base, unshaped):
    K = build_kernel(method, modes, base)
    checked_against_oracle(K, unshaped, TAS_LOCAL, localform.closed_form_local)


@pytest.mark.parametrize("make_form, declined, tas", [(closedform.closed_form, DECLINED, TAS),
                                                      (localform.closed_form_local, DECLINED_LOCAL, TAS_LOCAL)],
                         ids=["closed_form", "local"])
def test_closed_form_still_declines(make_form, declined, tas):
    def has_form(K, ua, k):
        try:
            ua.impulses(k)
        except InputError:  # no such order (as in checked_against_oracle)
            return False
        return make_form(K, ua, k) is not None

    for (method, modes, base), unshaped_list in declined.items():
        K = build_kernel(method, modes, base)
        for unshaped in unshaped_list:
            formed = [(ta, k) for ta in tas for k in range(3)
                      if has_form(K, make_unshaped(unshaped, ta), k)]
            assert formed == [], (_id(method, modes, base, unshaped), formed)


# The state-space sampler (``statespace``): the cascade of the kernel's factors, exact on the
# sample grid, against the quadrature oracle where partial fractions are well conditioned,
# and against itself across equal / near-equal rates where they are not.
CASCADE_CASES = [pytest.param(method, modes, base, unshaped,
                              id=f"{method}-{len(modes)}-{base}-{unshaped}")
                 for method, modes in (("proposed", (Mode(1.0, 0.2),)),
                                       ("proposed", (Mode(1.0, 0.1), Mode(2.7, 0.05))),
                                       ("proposed_undamped", (Mode(1.0, 0.1), Mode(2.7, 0.05))),
                                       ("proposed_robust", (Mode.from_damped(1.42, 0.15),
                                                            Mode.from_damped(3.1, 0.05))),
                                       ("zvd", (Mode(1.0, 0.1), Mode(2.7, 0.05), Mode(4.1, 0.0))))
                 for base in (("pulse", "trapezium") if method == "proposed" else ("pulse",))
                 for unshaped in UNSHAPED]


@pytest.mark.slow
@pytest.mark.parametrize("method, modes, base, unshaped", CASCADE_CASES)
def test_state_space_matches_quadrature(method, modes, base, unshaped):
    K = build_kernel(method, modes, base)
    # t_a off the grid: where a sample falls on a jump of u_a^(k) exactly, the cascade takes
    # the right limit and the impulse shapers' sum the window closed at both ends
    ua = make_unshaped(unshaped, 0.7305)
    rate = 200.0  # (the quadrature oracle is slow; the grid's spacing does not matter)
    n = int(np.ceil((K.length + ua.ta) * rate)) + 5
    t = np.arange(n + 1) / rate
    def oracle(k, x):  # impulse shapers: the sum of shifted copies of u_a^(k)
        if K.is_impulsive:
            return evaluation.shape_derivative(K, ua, k, x)
        return evaluation.shape_derivative_quadrature(K, ua, k, x, sub=8)

    for k in range(3):
        try:
            ua.impulses(k)
        except InputError:
            continue
        ref = oracle(k, t)
        scale = np.max(np.abs(ref))
        if k == 0:
            y, j1, j2 = statespace.sample(K, ua, 0, rate, n, integrals=True)
            v, p = quadrature.cumulative_integrals(lambda x: oracle(0, x), evaluation.shape_breakpoints(K, ua), t)
            assert np.max(np.abs(j1 - v)) <= 1e-12 * np.max(np.abs(v))
            assert np.max(np.abs(j2 - p)) <= 1e-12 * np.max(np.abs(p))
            i0, i1 = statespace.shape_moments(statespace.kernel_moments(K), K.length, ua)
            m0, m1 = quadrature.moments(lambda x: oracle(0, x), evaluation.shape_breakpoints(K, ua),
                                  K.length + ua.ta)
            assert i0 == pytest.approx(m0, rel=1e-12) and i1 == pytest.approx(m1, rel=1e-12)
        else:
            y = statespace.sample(K, ua, k, rate, n)
        assert np.max(np.abs(y - ref)) <= 10 * ORACLE_TOL[k] * scale, k


@pytest.mark.parametrize("base", ["pulse", "versine", "trapezium"])
def test_state_space_is_continuous_across_equal_rates(base):
    # the quadrature's partial fractions divide by the rate difference (1e-7 here) and lose
    # ~9 digits (the trapezium base: all of them); the cascade does not
    ua = make_unshaped("versine", 0.73)
    equal = build_kernel("proposed", (Mode(1.0, 0.1), Mode(1.0, 0.1)), base)
    near = build_kernel("proposed", (Mode(1.0, 0.1), Mode(1.0 + 1e-7, 0.1)), base)
    n = 2000
    t = np.arange(n + 1) / 1000.0
    ye = statespace.sample(equal, ua, 0, 1000.0, n)
    yn = statespace.sample(near, ua, 0, 1000.0, n)
    ref = evaluation.shape_derivative_quadrature(equal, ua, 0, t, sub=8)  # equal rates: exact terms
    assert np.max(np.abs(ye - ref)) <= 1e-12 * np.max(np.abs(ref))
    assert 1e-9 < np.max(np.abs(yn - ye)) / np.max(np.abs(ye)) < 1e-6


def test_design_uses_the_cascade_where_the_closed_form_declines():
    from zvshape_ros.shaping.design import _Shape

    modes = (Mode.from_damped(1.42, 0.15), Mode.from_damped(3.1, 0.05), Mode.from_damped(5.3, 0.02))
    K = build_kernel("proposed_robust", modes)
    sh = _Shape(K, make_unshaped("versine", 2.0))
    assert all(sh.state_space(k) for k in range(3))  # (6 factors: no closed form is tried)
    assert not _Shape(build_kernel("proposed", modes[:1]), sh.ua).state_space(0)
