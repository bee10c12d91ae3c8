"""Cubic spirals (Eq. 11-12): accuracy, convergence over a sweep of greenhouse targets, refusal."""

import math

import numpy as np
import pytest
from scipy.optimize import least_squares

from planners.spiral import SpiralConfig, SpiralSolver
from planners.types import PlanningError, VehicleGeometry

K_STEER = VehicleGeometry().max_curvature_per_m  # 1/1.128 m^-1
K_MAX = 1.0 / 8.0  # Table 4


@pytest.fixture(scope="module")
def solver():
    return SpiralSolver()


def dense_end(a, b, c, d, sf, n=4001):
    """Independent check: integrate Eq. 12 with composite Simpson on n points."""
    s = np.linspace(0.0, sf, n)
    phi = a * s + b * s**2 / 2 + c * s**3 / 3 + d * s**4 / 4
    w = np.ones(n)
    w[1:-1:2] = 4
    w[2:-1:2] = 2
    h = sf / (n - 1)
    return h / 3 * np.sum(w * np.cos(phi)), h / 3 * np.sum(w * np.sin(phi)), phi[-1], a + b * sf + c * sf**2 + d * sf**3


def peak_curvature(a, b, c, d, sf, n=2001):
    s = np.linspace(0.0, sf, n)
    return np.max(np.abs(a + b * s + c * s**2 + d * s**3))


def reference_peak(target):
    """An independent solver (scipy least squares on the raw (b, c, d, s_f) of Eq. 12, dense
    quadrature, several starts). Returns the peak |k| of the first non-loop spiral it finds to
    ``target`` (inf if none): the target is "feasible" under any bound above that."""
    xf, yf, hf = target

    def res(p):
        b, c, d, sf = p
        x, y, h, k = dense_end(0.0, b, c, d, sf, n=401)
        return [x - xf, y - yf, h - hf, k]

    chord = math.hypot(xf, yf)
    best = math.inf
    for scale in (1.0, 1.2, 1.6):
        sf0 = chord * scale * (1 + hf**2 / 5)
        sol = least_squares(res, [hf / sf0**2, 0.0, 0.0, sf0], bounds=([-50, -50, -50, 0.05], [50, 50, 50, 3 * chord]),
                            xtol=1e-12, ftol=1e-12, gtol=1e-12)
        if np.max(np.abs(sol.fun)) < 1e-7:
            best = min(best, peak_curvature(0.0, *sol.x))
            break
    return best


SWEEP = [
    (x, y, math.radians(h))
    for x in (1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 10.0)
    for y in (0.0, 0.5, 1.0, 1.5, 2.0)
    for h in (0.0, 15.0, 30.0, 45.0, 60.0)
]


@pytest.fixture(scope="module")
def reference_peaks():
    return np.array([reference_peak(t) for t in SWEEP])


@pytest.fixture(scope="module")
def sweep(solver):
    goals = np.array([[x, y, h, 0.0] for x, y, h in SWEEP])
    return goals, solver.solve((0.0, 0.0, 0.0, 0.0), goals)


def test_converged_candidates_meet_their_end_states(sweep):
    goals, res = sweep
    ok = np.flatnonzero(res.converged)
    assert len(ok) > 0.8 * len(goals)
    for i in ok:
        x, y, h, k = dense_end(res.a[i], res.b[i], res.c[i], res.d[i], res.s_f_m[i])
        assert math.hypot(x - goals[i, 0], y - goals[i, 1]) < 0.01
        assert abs(math.degrees(h - goals[i, 2])) < 0.5
        assert abs(k - goals[i, 3]) < 1e-9
        # the returned samples end there too, and follow Eq. 11
        assert math.hypot(res.x_m[i, -1] - goals[i, 0], res.y_m[i, -1] - goals[i, 1]) < 0.01
        s = res.s_m[i]
        k_poly = res.a[i] + res.b[i] * s + res.c[i] * s**2 + res.d[i] * s**3
        np.testing.assert_allclose(res.curvature_per_m[i], k_poly, atol=1e-9)
        assert res.max_abs_curvature_per_m[i] == pytest.approx(
            peak_curvature(res.a[i], res.b[i], res.c[i], res.d[i], res.s_f_m[i]), rel=1e-3, abs=1e-6)


@pytest.mark.parametrize("bound", [K_STEER, K_MAX], ids=["steering-limit", "k_max"])
def test_converges_on_every_feasible_target_of_the_sweep(sweep, reference_peaks, bound):
    goals, res = sweep
    feasible = np.flatnonzero(reference_peaks <= bound)
    assert len(feasible) >= 20  # the sweep is not vacuous under either bound
    missed = [SWEEP[i] for i in feasible if not res.converged[i]]
    assert missed == []
    # and what converged respects the bound wherever the reference found it feasible
    assert np.all(res.max_abs_curvature_per_m[feasible] <= bound + 1e-3)


def test_start_and_end_curvature_and_world_frame(solver):
    rng = np.random.default_rng(3)
    n = 200
    start = (3.0, -2.0, 0.7, 0.2)
    local = np.column_stack([rng.uniform(2, 10, n), rng.uniform(-2, 2, n), rng.uniform(-1, 1, n),
                             rng.uniform(-0.3, 0.3, n)])
    c, s = math.cos(start[2]), math.sin(start[2])
    goals = np.column_stack([start[0] + c * local[:, 0] - s * local[:, 1], start[1] + s * local[:, 0] + c * local[:, 1],
                             start[2] + local[:, 2], local[:, 3]])
    res = solver.solve(start, goals)
    ok = res.converged
    assert ok.mean() > 0.95
    np.testing.assert_allclose(res.curvature_per_m[ok, 0], 0.2, atol=1e-12)
    np.testing.assert_allclose(res.curvature_per_m[ok, -1], goals[ok, 3], atol=1e-9)
    np.testing.assert_allclose(res.x_m[ok, 0], start[0])
    end_err = np.hypot(res.x_m[ok, -1] - goals[ok, 0], res.y_m[ok, -1] - goals[ok, 1])
    assert end_err.max() < 0.01
    head_err = np.abs((res.heading_rad[ok, -1] - goals[ok, 2] + np.pi) % (2 * np.pi) - np.pi)
    assert np.degrees(head_err.max()) < 0.5


def test_warm_start_from_previous_solution(solver):
    goals = np.array([[x, y, 0.0, 0.0] for x in (4.0, 6.0, 8.0) for y in np.linspace(-1.5, 1.5, 7)])
    cold = solver.solve((0, 0, 0, 0.05), goals)
    # the next cycle: the cart moved 0.1 m, the end states did not
    warm = solver.solve((0.1, 0.0, 0.0, 0.05), goals, guess=cold.guess)
    colder = solver.solve((0.1, 0.0, 0.0, 0.05), goals)
    assert warm.converged.all() and colder.converged.all()
    assert warm.iterations.sum() <= colder.iterations.sum()
    np.testing.assert_allclose(warm.s_f_m, colder.s_f_m, atol=1e-3)


def test_unreachable_targets_are_refused_not_returned(solver):
    goals = np.array([[-1.0, 0.0, 0.0, 0.0],  # behind the cart, same heading: only a loop gets there
                      [5.0, 0.0, 0.0, 0.0]])
    res = solver.solve((0, 0, 0, 0), goals)
    assert not res.converged[0] and res.converged[1]
    assert np.all(np.isnan(res.x_m[0])) and np.isnan(res.s_f_m[0])
    with pytest.raises(PlanningError, match="did not converge"):
        res.path(0)
    p = res.path(1)
    assert p.length_m == pytest.approx(5.0, abs=1e-3)


def test_bad_input_raises(solver):
    with pytest.raises(ValueError, match="finite"):
        solver.solve((0, 0, float("nan"), 0), np.array([[1.0, 0, 0, 0]]))
    with pytest.raises(ValueError, match="non-finite"):
        solver.solve((0, 0, 0, 0), np.array([[np.nan, 0, 0, 0]]))
    with pytest.raises(ValueError, match="non-empty"):
        solver.solve((0, 0, 0, 0), np.zeros((0, 4)))
    with pytest.raises(ValueError):
        SpiralConfig(samples=1)


def test_compiled_newton_agrees_with_the_vectorised_reference(solver):
    """SpiralSolver._newton (compiled, per end state) against _newton_reference (numpy, all at once)
    on the sweep with start curvature, end curvature and rough table guesses: same convergence,
    same solutions to solver precision."""
    rng = np.random.default_rng(3)
    n = 400
    target = np.column_stack([rng.uniform(1, 10, n), rng.uniform(-2, 2, n), rng.uniform(-1.0, 1.0, n),
                              rng.uniform(-0.3, 0.3, n)])
    k0 = rng.uniform(-0.5, 0.5, n)
    q = solver._table_guess(k0, target) * rng.uniform(0.8, 1.25, (n, 3))  # a perturbed warm start
    q[~np.all(np.isfinite(q), axis=1)] = solver._arc_guess(target[~np.all(np.isfinite(q), axis=1)])
    p, sf, done, _, res = solver._newton(k0, target, q)
    p_ref, sf_ref, done_ref, _, res_ref = solver._newton_reference(k0, target, q)
    assert done.mean() > 0.9
    np.testing.assert_array_equal(done, done_ref)
    np.testing.assert_allclose(sf[done], sf_ref[done], rtol=0, atol=1e-6)
    np.testing.assert_allclose(p[done], p_ref[done], rtol=0, atol=1e-5)


def test_compiled_table_guess_equals_numpy(solver):
    """The compiled start guess (planners.spiral._table_guess_kernel) against _table_guess with
    _arc_guess where the table has no entry, bit for bit: rows asked for only, with table holes."""
    from planners.spiral import _table_guess_kernel

    rng = np.random.default_rng(5)
    n = 500
    target = np.column_stack([rng.uniform(-3, 10, n), rng.uniform(-6, 6, n), rng.uniform(-3.1, 3.1, n),
                              rng.uniform(-0.3, 0.3, n)])
    k0 = rng.uniform(-0.5, 0.5, n)
    cfg = solver.config
    table = solver._table.copy()
    table[rng.random(table.shape[:2]) < 0.2] = np.nan  # holes: the arc guess there
    holed = SpiralSolver.__new__(SpiralSolver)
    holed.config, holed._table = cfg, table
    need = rng.random(n) < 0.8
    got = np.full((n, 3), -7.0)
    _table_guess_kernel(k0, target, need, table, cfg.table_max_bearing_rad, cfg.table_max_heading_rad,
                        cfg.table_bearings - 1, cfg.table_headings - 1, got)
    want = holed._table_guess(k0, target)
    fallback = ~np.all(np.isfinite(want), axis=1)
    want[fallback] = SpiralSolver._arc_guess(target[fallback])
    want[~need] = -7.0
    assert (fallback & need).sum() > 20  # the arc guess is exercised
    np.testing.assert_array_equal(got, want)


def test_sampled_headings_and_acceptance_errors(solver):
    """The compiled sampler's wrapped world headings and end errors against their numpy definitions
    (from the start-frame samples, recomputed here in numpy)."""
    rng = np.random.default_rng(6)
    start = (1.0, -2.0, 2.9, 0.1)
    goals = np.column_stack([1.0 + rng.uniform(-8, -2, 60), -2.0 + rng.uniform(-3, 3, 60),
                             rng.uniform(-np.pi, np.pi, 60), rng.uniform(-0.2, 0.2, 60)])
    sp = solver.solve(start, goals)
    ok = sp.converged
    assert ok.sum() > 10
    ch, sh = math.cos(start[2]), math.sin(start[2])
    dx, dy = goals[:, 0] - start[0], goals[:, 1] - start[1]
    tx, ty = ch * dx + sh * dy, -sh * dx + ch * dy
    th = (goals[:, 2] - start[2] + np.pi) % (2 * np.pi) - np.pi
    ex, ey = sp.x_m[:, -1] - start[0], sp.y_m[:, -1] - start[1]
    np.testing.assert_allclose(np.hypot(ch * ex + sh * ey - tx, -sh * ex + ch * ey - ty)[ok], sp.end_error_m[ok],
                               atol=1e-12)
    dh = (sp.heading_rad[:, -1] - start[2] - th + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(np.abs(dh)[ok], sp.heading_error_rad[ok], atol=1e-9)
    assert np.all(np.abs(sp.heading_rad[ok]) <= np.pi)


def test_compiled_warm_start_rows_equal_numpy():
    """The warm-start rows of SpiralSolver.solve (_warm_rows_kernel, _warm_keep_kernel) against
    SpiralSolver._warm_start_reference, and _guess_kernel and _failed_kernel against their numpy
    statements, bit for bit: guesses close and far, NaN, infinite and non-positive lengths."""
    from planners.spiral import SpiralSolver, _failed_kernel, _guess_kernel, _warm_keep_kernel, _warm_rows_kernel

    solver = SpiralSolver()
    cfg = solver.config
    rng = np.random.default_rng(21)
    kept = 0
    for _ in range(200):
        n = 21
        goals = np.column_stack([rng.uniform(1, 9, n), rng.uniform(-2, 2, n), rng.uniform(-1, 1, n),
                                 rng.normal(0, 0.1, n)])
        k_start = float(rng.normal(0, 0.2))
        spirals = solver.solve((0.0, 0.0, 0.0, k_start), goals)
        guess = spirals.guess
        np.testing.assert_array_equal(guess, np.where(spirals.converged[:, None], np.column_stack(
            [spirals.knots_per_m[:, 1], spirals.knots_per_m[:, 2], spirals.s_f_m]), np.nan))
        guess = guess + rng.normal(0, 1e-3, guess.shape) * (rng.random((n, 1)) < 0.5)
        guess[rng.random(n) < 0.1, 2] = rng.choice([0.0, -1.0, np.inf])
        target, chord = goals.copy(), np.hypot(goals[:, 0], goals[:, 1])
        k0 = np.full(n, k_start)
        q_want = np.full((n, 3), np.nan)
        need_want = solver._warm_start_reference(k0, guess, target, chord, q_want)
        q_got = np.full((n, 3), np.nan)
        usable, pp, sf_try = _warm_rows_kernel(k_start, guess, target)
        assert usable.any()
        x, y, phi, _ = solver._eval(pp, sf_try, False)
        need_got = _warm_keep_kernel(x, y, phi, target, chord, usable, guess, cfg.warm_start_radius_m,
                                     cfg.warm_start_heading_rad, q_got)
        np.testing.assert_array_equal(need_got, need_want)
        assert q_got.tobytes() == q_want.tobytes()
        kept += int((~need_got).sum())
        sf = np.where(rng.random(n) < 0.2, -rng.random(n), spirals.s_f_m * rng.uniform(0.5, 4.0, n))
        done = rng.random(n) < 0.8
        np.testing.assert_array_equal(_failed_kernel(done, sf, chord, cfg.max_length_ratio),
                                      ~done | ~(sf > 0) | (sf > cfg.max_length_ratio * chord))
    assert kept > 1000
    assert _guess_kernel(np.zeros((0, 4)), np.zeros(0), np.zeros(0, dtype=bool)).shape == (0, 3)


def test_compiled_angles_equal_numpy():
    """_eval's angles at the quadrature nodes (_angles_kernel) against numpy's product, cos and sin."""
    from planners.spiral import _angles_kernel

    rng = np.random.default_rng(8)
    for _ in range(200):
        sf = rng.uniform(0.0, 30.0, 21)
        th_unit = rng.normal(0, 2.0, (21, 16))
        th = sf[:, None] * th_unit
        for g, w in zip(_angles_kernel(sf, th_unit), (th, np.cos(th), np.sin(th)), strict=True):
            assert g.tobytes() == w.tobytes()
