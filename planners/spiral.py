"""Cubic curvature polynomials ("cubic spirals") between a start state and many end states.

Paper section 3.2.1, Eq. 10-12: the candidate trajectories of the local planner are curves whose
curvature is a cubic in arc length,

    k(s) = a + b s + c s^2 + d s^3,                                    (Eq. 11)
    phi(s) = a s + b s^2/2 + c s^3/3 + d s^4/4,
    x(s) = int_0^s cos phi,   y(s) = int_0^s sin phi,                  (Eq. 10, 12)

with ``a = k(0)`` the cart's current curvature and ``p = (b, c, d, s_f)`` solved so that the end pose
and end curvature are met. Eq. 12 prints the curvature bound ``k(s_f) <= k_max`` at the end point; as
SPEC.md reads it the bound holds along the whole candidate, so each result carries its peak
``max |k(s)|`` over ``[0, s_f]`` (densely sampled) and the caller decides.

Readings and choices (ours):

- Unknowns. The four boundary conditions (x, y, phi, k at s_f) fix (b, c, d, s_f). We solve in the
  equivalent "knot" form of Kelly & Nagy / McNaughton: curvatures p0 = a, p1 = k(s_f/3),
  p2 = k(2 s_f/3), p3 = k(s_f) = k_f. The end curvature is then met exactly and Newton runs on the
  three remaining unknowns (p1, p2, s_f) against (x, y, phi) at s_f, which is better conditioned.
  (b, c, d) follow linearly from the knots and are returned.
- Quadrature. Positions are Gauss-Legendre sums on [0, s_f] in the normalised arc u = s / s_f
  (``SpiralConfig.quadrature_nodes`` nodes); the Jacobian is analytic, from the same sums.
  Newton steps are damped (s_f kept within a factor of 2 per step, backtracking while the
  residual grows). Each end state is solved on its own in one compiled loop (numba; a 3x3 step by
  Cramer's rule); :meth:`SpiralSolver._newton_reference` is the same iteration vectorised in numpy
  over all end states, kept as the readable form and checked against the compiled one in the tests.
- Warm starts. A table of solutions for unit chord length and zero end curvatures over (bearing
  of the end point, end heading) is built once per solver; the guess is scaled by the chord length
  (spirals are scale invariant: curvature scales with 1/length). A caller may add its own guess per
  end state (the previous cycle's solution); it is used where it already lands close to its target
  (``warm_start_radius_m`` per metre of chord, ``warm_start_heading_rad``), the table elsewhere.
  End states that fail from the best guess are retried once from a plain circular-arc guess.
- Acceptance. A candidate is ``converged`` only if Newton met ``newton_position_tol_m`` and
  ``newton_heading_tol_rad`` *and* the returned samples (integrated separately, by composite
  Gauss-Legendre per sample interval) end within ``accept_position_tol_m`` and
  ``accept_heading_tol_rad`` of the target, with ``0 < s_f <= max_length_ratio * chord``
  (longer curves are loops, not candidates). Non-converged candidates have NaN samples and
  :meth:`SpiralSet.path` refuses them, so none is ever returned as if it had converged.

Frames: start state and end states in the world frame; the solve happens in the start frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from planners.types import Path, PlanningError
from planners.validation import check_fields

# Knot form: (b s_f, c s_f^2, d s_f^3) = COEF @ (p0, p1, p2, p3); exact algebra, not tunables.
_B = np.array([-11.0, 18.0, -9.0, 2.0]) / 2.0
_C = np.array([18.0, -45.0, 36.0, -9.0]) / 2.0
_D = np.array([-9.0, 27.0, -27.0, 9.0]) / 2.0


def _phi_basis(u: np.ndarray) -> np.ndarray:
    """phi(u s_f) / s_f = basis(u) @ p for knot curvatures p = (p0..p3); shape (len(u), 4)."""
    u = np.asarray(u, dtype=float)[:, None]
    e0 = np.array([1.0, 0.0, 0.0, 0.0])
    return e0 * u + _B * u**2 / 2.0 + _C * u**3 / 3.0 + _D * u**4 / 4.0


def _k_basis(u: np.ndarray) -> np.ndarray:
    """k(u s_f) = basis(u) @ p; shape (len(u), 4)."""
    u = np.asarray(u, dtype=float)[:, None]
    e0 = np.array([1.0, 0.0, 0.0, 0.0])
    return e0 + _B * u + _C * u**2 + _D * u**3


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class SpiralConfig:
    """Numerics of the cubic-spiral solver. Every value here is ours (the paper gives none)."""

    quadrature_nodes: int = 16  # Gauss-Legendre nodes on [0, s_f] for Newton (ours)
    samples: int = 31  # samples returned per candidate, s_f/(samples-1) apart (ours)
    sample_quadrature_nodes: int = 2  # Gauss-Legendre nodes per sample interval (ours)
    max_iterations: int = 25  # Newton iterations (ours)
    backtracking_steps: int = 4  # step halvings while the residual grows (ours)
    newton_position_tol_m: float = 1e-4  # (ours)
    newton_heading_tol_rad: float = 1e-4  # (ours)
    accept_position_tol_m: float = 5e-3  # sampled end point vs target (ours; the tests ask < 1 cm)
    accept_heading_tol_rad: float = math.radians(0.25)  # (ours; the tests ask < 0.5 deg)
    max_length_ratio: float = 3.0  # s_f / chord above this is a loop, rejected (ours)
    peak_samples: int = 129  # |k| sampled this densely for the peak curvature (ours)
    table_bearings: int = 41  # warm-start table: end-point bearings over +/- table_max_bearing
    table_headings: int = 49  # warm-start table: end headings over +/- table_max_heading
    table_max_bearing_rad: float = math.radians(100.0)
    table_max_heading_rad: float = math.radians(180.0)
    warm_start_radius_m: float = 0.05  # a caller's guess is used when its end point is this close,
    warm_start_heading_rad: float = 0.05  # per metre of chord, and its heading this close (ours)

    def __post_init__(self) -> None:
        check_fields(self, nonnegative=False)  # real, finite numbers; signs and ranges below
        if self.quadrature_nodes < 4 or self.sample_quadrature_nodes < 1:
            raise ValueError("SpiralConfig: quadrature_nodes >= 4 and sample_quadrature_nodes >= 1")
        if self.samples < 2:
            raise ValueError(f"SpiralConfig.samples must be >= 2, got {self.samples}")
        if self.max_iterations < 1 or self.backtracking_steps < 0:
            raise ValueError("SpiralConfig: max_iterations >= 1 and backtracking_steps >= 0")
        for name in ("newton_position_tol_m", "newton_heading_tol_rad", "accept_position_tol_m",
                     "accept_heading_tol_rad"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SpiralConfig.{name} must be > 0, got {getattr(self, name)}")
        if not self.max_length_ratio >= 1.0:  # a spiral is never shorter than its chord
            raise ValueError(f"SpiralConfig.max_length_ratio must be >= 1, got {self.max_length_ratio}")
        if self.peak_samples < 2:
            raise ValueError(f"SpiralConfig.peak_samples must be >= 2, got {self.peak_samples}")
        if self.table_bearings < 3 or self.table_headings < 3:
            raise ValueError("SpiralConfig: the warm-start table needs >= 3 bearings and headings")
        for name in ("table_max_bearing_rad", "table_max_heading_rad"):  # the table spans +/- it
            if not 0 < getattr(self, name) <= math.pi * (1.0 + 1e-6):  # pi as a float32 is a hair above
                raise ValueError(f"SpiralConfig.{name} must be in (0, pi], got {getattr(self, name)}")
        for name in ("warm_start_radius_m", "warm_start_heading_rad"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"SpiralConfig.{name} must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True, eq=False)
class SpiralSet:
    """Cubic spirals from one start state to N end states (world frame).

    Coefficients ``a, b, c, d`` (Eq. 11) and ``s_f_m`` have shape (N,); the knot curvatures
    ``knots_per_m`` (N, 4) = (k(0), k(s_f/3), k(2 s_f/3), k(s_f)). Sampled arrays have shape
    (N, samples): rows of non-converged candidates are NaN. ``end_error_m`` and
    ``heading_error_rad`` compare each sampled end point with its target (NaN if not converged);
    ``max_abs_curvature_per_m`` is the peak of |k(s)| on [0, s_f], sampled at ``peak_samples``
    points (at 129 points it is below the true peak by less than |k''| s_f^2 / 131072);
    ``curvature_integral`` is ``int_0^{s_f} k^2 ds``, exact (Eq. 17's Cr before normalisation).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    s_f_m: np.ndarray
    knots_per_m: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    heading_rad: np.ndarray
    curvature_per_m: np.ndarray
    s_m: np.ndarray
    end_error_m: np.ndarray
    heading_error_rad: np.ndarray
    max_abs_curvature_per_m: np.ndarray
    curvature_integral: np.ndarray

    def __len__(self) -> int:
        return len(self.converged)

    @property
    def guess(self) -> np.ndarray:
        """(N, 3) warm start for a later solve: (p1, p2, s_f), NaN where not converged."""
        return _guess_kernel(self.knots_per_m, self.s_f_m, self.converged)

    def path(self, i: int) -> Path:
        """Candidate ``i`` as a :class:`Path`; raises :class:`PlanningError` if it did not converge."""
        if not self.converged[i]:
            raise PlanningError(f"spiral candidate {i} did not converge")
        return Path(
            self.x_m[i].copy(),
            self.y_m[i].copy(),
            self.heading_rad[i].copy(),
            self.curvature_per_m[i].copy(),
            self.s_m[i].copy(),
        )


class SpiralSolver:
    """Vectorised Newton solver for cubic spirals, with its warm-start table built once."""

    def __init__(self, config: SpiralConfig | None = None) -> None:
        self.config = config or SpiralConfig()
        cfg = self.config
        nodes, weights = np.polynomial.legendre.leggauss(cfg.quadrature_nodes)
        self._u = 0.5 * (nodes + 1.0)
        self._w = 0.5 * weights
        self._phi_b = _phi_basis(self._u)  # (Q, 4)
        self._phi_end = _phi_basis(np.array([1.0]))[0]  # (4,) = (1, 3, 3, 1) / 8
        # Samples: u_j = j/(M-1); positions by composite Gauss-Legendre on each interval.
        m = cfg.samples
        self._us = np.linspace(0.0, 1.0, m)
        gn, gw = np.polynomial.legendre.leggauss(cfg.sample_quadrature_nodes)
        h = 1.0 / (m - 1)
        sub_u = (self._us[:-1, None] + 0.5 * h * (gn[None, :] + 1.0)).ravel()
        self._sub_phi_b = _phi_basis(sub_u)  # ((M-1) G, 4)
        self._sub_w = np.tile(0.5 * h * gw, m - 1)
        self._sub_shape = (m - 1, cfg.sample_quadrature_nodes)
        self._samp_phi_b = _phi_basis(self._us)  # (M, 4)
        self._samp_k_b = _k_basis(self._us)  # (M, 4)
        self._peak_k_b = _k_basis(np.linspace(0.0, 1.0, cfg.peak_samples))  # (Kp, 4)
        # int_0^1 k(u)^2 du = p @ _k2 @ p (Gauss-Legendre with 4 nodes is exact for a degree-6 integrand)
        gn4, gw4 = np.polynomial.legendre.leggauss(4)
        kb4 = _k_basis(0.5 * (gn4 + 1.0))
        self._k2 = (kb4.T * (0.5 * gw4)) @ kb4  # (4, 4)
        self._build_table()

    # ------------------------------------------------------------------ core numerics
    def _eval(self, p: np.ndarray, sf: np.ndarray, jacobian: bool):
        """End state (x, y, phi) in the start frame for knots p (N, 4) and lengths sf (N,)."""
        th_unit = p @ self._phi_b.T  # (N, Q): phi / s_f at the nodes
        th, cos_t, sin_t = _angles_kernel(sf, th_unit)  # sf[:, None] * th_unit, its cos and sin
        ic = cos_t @ self._w
        is_ = sin_t @ self._w
        x = sf * ic
        y = sf * is_
        phi = sf * (p @ self._phi_end)
        if not jacobian:
            return x, y, phi, None
        wc = cos_t * self._w
        ws = sin_t * self._w
        sf2 = sf * sf
        jac = np.empty((len(sf), 3, 3))
        # d/d p1, d/d p2
        jac[:, 0, 0:2] = -sf2[:, None] * (ws @ self._phi_b[:, 1:3])
        jac[:, 1, 0:2] = sf2[:, None] * (wc @ self._phi_b[:, 1:3])
        jac[:, 2, 0:2] = sf[:, None] * self._phi_end[1:3]
        # d/d s_f
        jac[:, 0, 2] = ic - np.einsum("nq,nq->n", ws, th)
        jac[:, 1, 2] = is_ + np.einsum("nq,nq->n", wc, th)
        jac[:, 2, 2] = p @ self._phi_end
        return x, y, phi, jac

    @staticmethod
    def _residual(x, y, phi, target):
        return np.column_stack([x - target[:, 0], y - target[:, 1], phi - target[:, 2]])

    def _newton(self, k0: np.ndarray, target: np.ndarray, q: np.ndarray):
        """Damped Newton on (p1, p2, s_f). target (N, 4) = (x, y, phi, k_f) in the start frame.

        Returns the knots (N, 4), s_f, whether each met the tolerances, iterations and residuals."""
        cfg = self.config
        return _newton_kernel(
            np.ascontiguousarray(k0, dtype=float), np.ascontiguousarray(target, dtype=float),
            np.ascontiguousarray(q, dtype=float), self._phi_b, self._w, self._phi_end,
            cfg.max_iterations, cfg.backtracking_steps, cfg.newton_position_tol_m**2, cfg.newton_heading_tol_rad,
        )

    def _newton_reference(self, k0: np.ndarray, target: np.ndarray, q: np.ndarray):
        """:meth:`_newton` vectorised in numpy over all end states (the readable form)."""
        cfg = self.config
        n = len(target)
        p = np.column_stack([k0, q[:, 0], q[:, 1], target[:, 3]])
        sf = q[:, 2].copy()
        iters = np.zeros(n, dtype=int)
        x, y, phi, jac = self._eval(p, sf, True)
        r = self._residual(x, y, phi, target)
        tol_p2 = cfg.newton_position_tol_m**2
        for _ in range(cfg.max_iterations):
            done = (r[:, 0] ** 2 + r[:, 1] ** 2 < tol_p2) & (np.abs(r[:, 2]) < cfg.newton_heading_tol_rad)
            active = ~done & np.isfinite(sf)
            if not active.any():
                break
            iters += active
            with np.errstate(all="ignore"):
                det = np.linalg.det(jac)
            ok = active & np.isfinite(det) & (np.abs(det) > 1e-14)
            if not ok.any():
                break
            step = np.zeros((n, 3))
            step[ok] = np.linalg.solve(jac[ok], -r[ok][:, :, None])[:, :, 0]
            # keep s_f positive and within a factor of two per step
            step[:, 2] = np.clip(sf + step[:, 2], 0.5 * sf, 2.0 * sf) - sf
            norm0 = np.einsum("ij,ij->i", r, r)
            trial_p = p.copy()
            trial_p[:, 1:3] += step[:, 0:2]
            trial_sf = sf + step[:, 2]
            tx, ty, tphi, tjac = self._eval(trial_p, trial_sf, True)
            tr = self._residual(tx, ty, tphi, target)
            worse = ok & ~(np.einsum("ij,ij->i", tr, tr) < norm0)
            if worse.any():
                # backtracking on the rows whose residual grew
                alpha = np.ones(n)
                for _bt in range(cfg.backtracking_steps):
                    alpha = np.where(worse, 0.5 * alpha, alpha)
                    trial_p[:, 1:3] = p[:, 1:3] + alpha[:, None] * step[:, 0:2]
                    trial_sf = sf + alpha * step[:, 2]
                    tx, ty, tphi, _ = self._eval(trial_p, trial_sf, False)
                    tr = self._residual(tx, ty, tphi, target)
                    worse = ok & ~(np.einsum("ij,ij->i", tr, tr) < norm0)
                    if not worse.any():
                        break
                accept = ok & np.isfinite(trial_sf) & (trial_sf > 0)
                p[accept, 1:3] = trial_p[accept, 1:3]
                sf[accept] = trial_sf[accept]
                x, y, phi, jac = self._eval(p, sf, True)
                r = self._residual(x, y, phi, target)
            else:
                accept = ok & np.isfinite(trial_sf) & (trial_sf > 0)
                p[accept, 1:3] = trial_p[accept, 1:3]
                sf[accept] = trial_sf[accept]
                r[accept] = tr[accept]
                jac[accept] = tjac[accept]
        done = (r[:, 0] ** 2 + r[:, 1] ** 2 < tol_p2) & (np.abs(r[:, 2]) < cfg.newton_heading_tol_rad)
        return p, sf, done, iters, r

    # ------------------------------------------------------------------ warm starts
    @staticmethod
    def _arc_guess(target: np.ndarray) -> np.ndarray:
        """Plain guess (p1, p2, s_f): constant curvature meeting the end heading."""
        chord = np.hypot(target[:, 0], target[:, 1])
        dphi = target[:, 2]
        sf = chord * (1.0 + dphi**2 / 5.0)
        sf = np.maximum(sf, 1e-3)
        k = dphi / sf
        return np.column_stack([k, k, sf])

    def _build_table(self) -> None:
        """Unit-chord solutions over (bearing, end heading) with zero end curvatures."""
        cfg = self.config
        bearings = np.linspace(-cfg.table_max_bearing_rad, cfg.table_max_bearing_rad, cfg.table_bearings)
        headings = np.linspace(-cfg.table_max_heading_rad, cfg.table_max_heading_rad, cfg.table_headings)
        bb, hh = np.meshgrid(bearings, headings, indexing="ij")
        target = np.column_stack([np.cos(bb).ravel(), np.sin(bb).ravel(), hh.ravel(), np.zeros(bb.size)])
        k0 = np.zeros(len(target))
        q0 = self._arc_guess(target)
        p, sf, ok, _, _ = self._newton(k0, target, q0)
        sol = np.column_stack([p[:, 1], p[:, 2], sf])
        ok &= (sf > 0) & (sf <= cfg.max_length_ratio)
        sol[~ok] = np.nan
        sol = sol.reshape(cfg.table_bearings, cfg.table_headings, 3)
        # continuation: retry failed cells from a solved neighbour's solution, a few sweeps
        for _sweep in range(6):
            bad = np.isnan(sol[..., 2])
            if not bad.any():
                break
            guess = np.full_like(sol, np.nan)
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                shifted = np.roll(sol, (di, dj), axis=(0, 1))
                if di == 1:
                    shifted[0] = np.nan
                elif di == -1:
                    shifted[-1] = np.nan
                if dj == 1:
                    shifted[:, 0] = np.nan
                elif dj == -1:
                    shifted[:, -1] = np.nan
                take = np.isnan(guess[..., 2]) & ~np.isnan(shifted[..., 2])
                guess[take] = shifted[take]
            retry = bad & ~np.isnan(guess[..., 2])
            if not retry.any():
                break
            idx = np.flatnonzero(retry.ravel())
            p, sf, ok, _, _ = self._newton(k0[idx], target[idx], guess.reshape(-1, 3)[idx])
            ok &= (sf > 0) & (sf <= cfg.max_length_ratio)
            flat = sol.reshape(-1, 3)
            flat[idx[ok]] = np.column_stack([p[ok, 1], p[ok, 2], sf[ok]])
        self._table = sol
        self._table_bearings = bearings
        self._table_headings = headings

    def _table_guess(self, k0: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Nearest table entry, scaled by chord length, shifted for non-zero end curvatures."""
        cfg = self.config
        chord = np.maximum(np.hypot(target[:, 0], target[:, 1]), 1e-6)
        bearing = np.arctan2(target[:, 1], target[:, 0])
        nb = cfg.table_bearings - 1
        nh = cfg.table_headings - 1
        ib = np.rint((bearing + cfg.table_max_bearing_rad) / (2 * cfg.table_max_bearing_rad) * nb)
        ih = np.rint((target[:, 2] + cfg.table_max_heading_rad) / (2 * cfg.table_max_heading_rad) * nh)
        ib = np.clip(ib, 0, nb).astype(np.intp)
        ih = np.clip(ih, 0, nh).astype(np.intp)
        unit = self._table[ib, ih]  # (N, 3): (p1 D, p2 D, s_f / D)
        guess = np.column_stack([unit[:, 0] / chord, unit[:, 1] / chord, unit[:, 2] * chord])
        # end curvatures: keep the heading integral (Simpson 3/8 of the knots) unchanged
        shift = (k0 + target[:, 3]) / 6.0
        guess[:, 0] -= shift
        guess[:, 1] -= shift
        return guess

    # ------------------------------------------------------------------ public API
    def solve(
        self,
        start: tuple[float, float, float, float] | np.ndarray,
        goals: np.ndarray,
        guess: np.ndarray | None = None,
    ) -> SpiralSet:
        """Spirals from ``start = (x, y, heading, curvature)`` to ``goals`` (N, 4), world frame.

        ``guess`` (N, 3) is an optional warm start per goal, (p1, p2, s_f) as in
        :attr:`SpiralSet.guess`, NaN rows meaning "none": the previous cycle's solution.
        """
        start = np.asarray(start, dtype=float).reshape(-1)
        goals = np.atleast_2d(np.asarray(goals, dtype=float))
        if start.shape != (4,) or not all(math.isfinite(v) for v in start.tolist()):
            raise ValueError(f"spiral start must be four finite numbers (x, y, heading, k), got {start}")
        if goals.ndim != 2 or goals.shape[1] != 4 or len(goals) == 0:
            raise ValueError(f"spiral goals must be a non-empty (N, 4) array, got shape {goals.shape}")
        if not np.isfinite(goals).all():
            raise ValueError("spiral goals contain non-finite values")
        cfg = self.config
        n = len(goals)
        x0, y0, h0, k_start = start.tolist()
        target, chord = _start_frame_kernel(x0, y0, h0, goals)
        k0 = np.full(n, k_start)

        q = np.full((n, 3), np.nan)
        need_table = np.ones(n, dtype=bool)
        if guess is not None:
            guess = np.asarray(guess, dtype=float)
            if guess.shape != (n, 3):
                raise ValueError(f"spiral guess must have shape ({n}, 3), got {guess.shape}")
            # a warm start close enough to its target is kept; the others get the table's (the
            # rows to try and where they land: compiled, :meth:`_warm_start_reference` the numpy form)
            usable, pp, sf_try = _warm_rows_kernel(k_start, guess, target)
            if usable.any():
                x, y, phi, _ = self._eval(pp, sf_try, False)
                need_table = _warm_keep_kernel(x, y, phi, target, chord, usable, guess, cfg.warm_start_radius_m,
                                               cfg.warm_start_heading_rad, q)
        if need_table.any():
            _table_guess_kernel(k0, target, need_table, self._table, cfg.table_max_bearing_rad,
                                cfg.table_max_heading_rad, cfg.table_bearings - 1, cfg.table_headings - 1, q)

        p, sf, done, iters, _ = self._newton(k0, target, q)
        fail = _failed_kernel(done, sf, chord, cfg.max_length_ratio)
        if fail.any():
            idx = np.flatnonzero(fail)
            p2, sf2, done2, it2, _ = self._newton(k0[idx], target[idx], self._arc_guess(target[idx]))
            good = done2 & (sf2 > 0) & (sf2 <= cfg.max_length_ratio * chord[idx])
            p[idx[good]] = p2[good]
            sf[idx[good]] = sf2[good]
            done[idx[good]] = True
            iters[idx] += it2
        return self._finish(start, goals, target, chord, p, sf, done, iters)

    def _warm_start_reference(self, k0, guess, target, chord, q):
        """The warm-start rows of :meth:`solve` in numpy (the readable form of :func:`_warm_rows_kernel`
        and :func:`_warm_keep_kernel`): the caller's guesses (N, 3) that are finite with s_f > 0 and
        land within the warm-start radius and heading of their targets are written into ``q``; returns
        the rows that still need the table's guess."""
        cfg = self.config
        usable = np.isfinite(guess).all(axis=1) & (guess[:, 2] > 0)
        if not usable.any():
            return np.ones(len(guess), dtype=bool)
        pp = np.column_stack([k0, guess[:, 0], guess[:, 1], target[:, 3]])
        x, y, phi, _ = self._eval(pp, np.where(usable, guess[:, 2], 1.0), False)
        close = usable & (np.hypot(x - target[:, 0], y - target[:, 1])
                          < cfg.warm_start_radius_m * np.maximum(chord, 1.0))
        close &= np.abs(phi - target[:, 2]) < cfg.warm_start_heading_rad
        q[close] = guess[close]
        return ~close

    def _finish(self, start, goals, target, chord, p, sf, done, iters) -> SpiralSet:
        cfg = self.config
        x0, y0, h0, _ = start.tolist()
        # samples (composite Gauss-Legendre between sample points), in the world frame, of the spirals
        # that met the tolerances with 0 < s_f <= max_length_ratio chord (s_f = 1 for the others); the
        # acceptance test on the start-frame end point and heading; NaN rows where it fails
        ok, sf_safe, wx, wy, wh, ks, ss, end_err, head_err, peak = _sample_kernel(
            np.ascontiguousarray(p), sf, done, chord, cfg.max_length_ratio, cfg.accept_position_tol_m,
            cfg.accept_heading_tol_rad, self._sub_phi_b, self._sub_w, self._sub_shape[1], self._samp_phi_b,
            self._samp_k_b, self._us, self._peak_k_b, x0, y0, h0, target,
        )
        # (b, c, d) from the knots
        b = (p @ _B) / sf_safe
        c = (p @ _C) / sf_safe**2
        d = (p @ _D) / sf_safe**3
        bad = ~ok
        if bad.any():
            for arr in (b, c, d):
                arr[bad] = np.nan
        sf_out = np.where(bad, np.nan, sf)
        return SpiralSet(
            a=p[:, 0].copy(), b=b, c=c, d=d, s_f_m=sf_out, knots_per_m=p, converged=ok,
            iterations=iters, x_m=wx, y_m=wy, heading_rad=wh, curvature_per_m=ks, s_m=ss,
            end_error_m=end_err, heading_error_rad=head_err, max_abs_curvature_per_m=peak,
            curvature_integral=np.where(bad, np.nan, sf_safe * np.einsum("ni,ij,nj->n", p, self._k2, p)),
        )


# ---------------------------------------------------------------------------- compiled Newton
@njit(cache=True)
def _eval_row(p0, p1, p2, p3, sf, phi_b, w, phi_end, jac, want_jac):  # pragma: no cover - compiled
    """End state (x, y, phi) of one spiral in its start frame; its Jacobian in ``jac`` if asked."""
    ic = 0.0
    is_ = 0.0
    s1 = s2 = c1 = c2 = st = ct = 0.0
    for q in range(w.shape[0]):
        th = sf * (p0 * phi_b[q, 0] + p1 * phi_b[q, 1] + p2 * phi_b[q, 2] + p3 * phi_b[q, 3])
        wc = math.cos(th) * w[q]
        ws = math.sin(th) * w[q]
        ic += wc
        is_ += ws
        if want_jac:
            s1 += ws * phi_b[q, 1]
            s2 += ws * phi_b[q, 2]
            c1 += wc * phi_b[q, 1]
            c2 += wc * phi_b[q, 2]
            st += ws * th
            ct += wc * th
    pe = p0 * phi_end[0] + p1 * phi_end[1] + p2 * phi_end[2] + p3 * phi_end[3]
    if want_jac:
        sf2 = sf * sf
        jac[0, 0], jac[0, 1], jac[0, 2] = -sf2 * s1, -sf2 * s2, ic - st
        jac[1, 0], jac[1, 1], jac[1, 2] = sf2 * c1, sf2 * c2, is_ + ct
        jac[2, 0], jac[2, 1], jac[2, 2] = sf * phi_end[1], sf * phi_end[2], pe
    return sf * ic, sf * is_, sf * pe


@njit(cache=True)
def _det3(m):  # pragma: no cover - compiled
    return (m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
            - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
            + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]))


@njit(cache=True)
def _newton_kernel(k0, target, q, phi_b, w, phi_end, max_iter, bt_steps, tol_p2, tol_h):  # pragma: no cover
    n = target.shape[0]
    knots = np.empty((n, 4))
    sf_out = np.empty(n)
    done = np.zeros(n, dtype=np.bool_)
    iters = np.zeros(n, dtype=np.int64)
    res = np.empty((n, 3))
    jac = np.empty((3, 3))
    tjac = np.empty((3, 3))
    m = np.empty((3, 3))
    step = np.empty(3)
    for i in range(n):
        p0, p1, p2, p3, sf = k0[i], q[i, 0], q[i, 1], target[i, 3], q[i, 2]
        gx, gy, gh = target[i, 0], target[i, 1], target[i, 2]
        x, y, phi = _eval_row(p0, p1, p2, p3, sf, phi_b, w, phi_end, jac, True)
        r0, r1, r2 = x - gx, y - gy, phi - gh
        for _ in range(max_iter):
            if r0 * r0 + r1 * r1 < tol_p2 and abs(r2) < tol_h:
                break
            if not math.isfinite(sf):
                break
            iters[i] += 1
            det = _det3(jac)
            if not (math.isfinite(det) and abs(det) > 1e-14):
                break
            for col in range(3):  # Cramer's rule for jac @ step = -r
                m[:, :] = jac
                m[0, col], m[1, col], m[2, col] = -r0, -r1, -r2
                step[col] = _det3(m) / det
            step[2] = min(max(sf + step[2], 0.5 * sf), 2.0 * sf) - sf
            norm0 = r0 * r0 + r1 * r1 + r2 * r2
            tp1, tp2, tsf = p1 + step[0], p2 + step[1], sf + step[2]
            x, y, phi = _eval_row(p0, tp1, tp2, p3, tsf, phi_b, w, phi_end, tjac, True)
            t0, t1, t2 = x - gx, y - gy, phi - gh
            if t0 * t0 + t1 * t1 + t2 * t2 < norm0:
                if math.isfinite(tsf) and tsf > 0:
                    p1, p2, sf = tp1, tp2, tsf
                    r0, r1, r2 = t0, t1, t2
                    jac[:, :] = tjac
            else:  # backtracking while the residual grew
                alpha = 1.0
                for _bt in range(bt_steps):
                    alpha *= 0.5
                    tp1, tp2, tsf = p1 + alpha * step[0], p2 + alpha * step[1], sf + alpha * step[2]
                    x, y, phi = _eval_row(p0, tp1, tp2, p3, tsf, phi_b, w, phi_end, tjac, False)
                    t0, t1, t2 = x - gx, y - gy, phi - gh
                    if t0 * t0 + t1 * t1 + t2 * t2 < norm0:
                        break
                if math.isfinite(tsf) and tsf > 0:
                    p1, p2, sf = tp1, tp2, tsf
                    x, y, phi = _eval_row(p0, p1, p2, p3, sf, phi_b, w, phi_end, jac, True)
                    r0, r1, r2 = x - gx, y - gy, phi - gh
        knots[i, 0], knots[i, 1], knots[i, 2], knots[i, 3] = p0, p1, p2, p3
        sf_out[i] = sf
        res[i, 0], res[i, 1], res[i, 2] = r0, r1, r2
        done[i] = r0 * r0 + r1 * r1 < tol_p2 and abs(r2) < tol_h
    return knots, sf_out, done, iters, res


@njit(cache=True)
def _sample_kernel(p, sf_in, done, chord, max_ratio, tol_pos, tol_head,  # noqa: C901 - one pass per spiral
                   sub_phi_b, sub_w, n_sub, samp_phi_b, samp_k_b, us, peak_k_b, x0, y0, h0, target):  # pragma: no cover
    """Which spirals are accepted (Newton ``done``, ``0 < s_f <= max_ratio chord`` and the sampled end
    within ``tol_pos`` and ``tol_head`` of ``target`` (N, 4)), their lengths with 1 for those refused
    before sampling, and the samples of each: world x, y, heading (wrapped); curvature; arc length;
    the distance and the heading difference (absolute, wrapped) of the start-frame end point from the
    target's; and the peak |k| over ``peak_k_b``'s points; NaN where not accepted."""
    n = p.shape[0]
    m = us.shape[0]
    ok = np.empty(n, dtype=np.bool_)
    sf = np.empty(n)
    for i in range(n):
        ok[i] = done[i] and sf_in[i] > 0 and sf_in[i] <= max_ratio * chord[i]
        sf[i] = sf_in[i] if ok[i] else 1.0
    wx = np.empty((n, m))
    wy = np.empty((n, m))
    wh = np.empty((n, m))
    ks = np.empty((n, m))
    ss = np.empty((n, m))
    end_err = np.empty(n)
    head_err = np.empty(n)
    peak = np.empty(n)
    ch, sh = math.cos(h0), math.sin(h0)
    for i in range(n):
        p0, p1, p2, p3, f = p[i, 0], p[i, 1], p[i, 2], p[i, 3], sf[i]
        zx = 0.0
        zy = 0.0
        for j in range(m):
            if j > 0:
                dx = 0.0
                dy = 0.0
                for g in range((j - 1) * n_sub, j * n_sub):
                    th = f * (p0 * sub_phi_b[g, 0] + p1 * sub_phi_b[g, 1] + p2 * sub_phi_b[g, 2] + p3 * sub_phi_b[g, 3])
                    dx += math.cos(th) * sub_w[g]
                    dy += math.sin(th) * sub_w[g]
                zx += dx * f
                zy += dy * f
            wx[i, j] = x0 + ch * zx - sh * zy
            wy[i, j] = y0 + sh * zx + ch * zy
            th = f * (p0 * samp_phi_b[j, 0] + p1 * samp_phi_b[j, 1] + p2 * samp_phi_b[j, 2] + p3 * samp_phi_b[j, 3])
            wh[i, j] = _wrap1(th + h0)
            ks[i, j] = p0 * samp_k_b[j, 0] + p1 * samp_k_b[j, 1] + p2 * samp_k_b[j, 2] + p3 * samp_k_b[j, 3]
            ss[i, j] = f * us[j]
        end_err[i] = math.hypot(zx - target[i, 0], zy - target[i, 1])
        head_err[i] = abs(_wrap1(th - target[i, 2]))
        ok[i] = ok[i] and end_err[i] < tol_pos and head_err[i] < tol_head
        top = 0.0
        for j in range(peak_k_b.shape[0]):
            k = abs(p0 * peak_k_b[j, 0] + p1 * peak_k_b[j, 1] + p2 * peak_k_b[j, 2] + p3 * peak_k_b[j, 3])
            if k > top:
                top = k
        peak[i] = top
        if not ok[i]:
            wx[i, :] = wy[i, :] = wh[i, :] = ks[i, :] = ss[i, :] = np.nan
            end_err[i] = head_err[i] = peak[i] = np.nan
    return ok, sf, wx, wy, wh, ks, ss, end_err, head_err, peak


@njit(cache=True)
def _wrap1(a):  # pragma: no cover - compiled
    """:func:`_wrap` of one number (the same floating-point steps as numpy's)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True)
def _start_frame_kernel(x0, y0, h0, goals):  # pragma: no cover - compiled
    """The goals (N, 4) in the start frame (x, y, heading wrapped, curvature) and their chords."""
    n = goals.shape[0]
    target = np.empty((n, 4))
    chord = np.empty(n)
    ch, sh = math.cos(h0), math.sin(h0)
    for i in range(n):
        dx = goals[i, 0] - x0
        dy = goals[i, 1] - y0
        target[i, 0] = ch * dx + sh * dy
        target[i, 1] = -sh * dx + ch * dy
        target[i, 2] = _wrap1(goals[i, 2] - h0)
        target[i, 3] = goals[i, 3]
        chord[i] = math.hypot(target[i, 0], target[i, 1])
    return target, chord


@njit(cache=True)
def _table_guess_kernel(k0, target, need, table, max_bearing, max_heading, nb, nh, q):  # pragma: no cover
    """Rows ``need`` of ``q`` (N, 3): :meth:`SpiralSolver._table_guess`, and
    :meth:`SpiralSolver._arc_guess` where the table has no entry (NaN)."""
    for i in range(target.shape[0]):
        if not need[i]:
            continue
        tx, ty, th, tk = target[i, 0], target[i, 1], target[i, 2], target[i, 3]
        chord = max(math.hypot(tx, ty), 1e-6)
        ib = int(min(max(np.rint((math.atan2(ty, tx) + max_bearing) / (2 * max_bearing) * nb), 0.0), nb))
        ih = int(min(max(np.rint((th + max_heading) / (2 * max_heading) * nh), 0.0), nh))
        g0, g1, g2 = table[ib, ih, 0] / chord, table[ib, ih, 1] / chord, table[ib, ih, 2] * chord
        shift = (k0[i] + tk) / 6.0
        g0 -= shift
        g1 -= shift
        if math.isfinite(g0) and math.isfinite(g1) and math.isfinite(g2):
            q[i, 0], q[i, 1], q[i, 2] = g0, g1, g2
        else:  # the plain circular arc
            sf = max(math.hypot(tx, ty) * (1.0 + th * th / 5.0), 1e-3)
            q[i, 0], q[i, 1], q[i, 2] = th / sf, th / sf, sf


@njit(cache=True)
def _guess_kernel(knots, s_f, converged):  # pragma: no cover - compiled
    """:attr:`SpiralSet.guess`: (p1, p2, s_f) per spiral, NaN rows where not converged."""
    n = knots.shape[0]
    g = np.empty((n, 3))
    for i in range(n):
        if converged[i]:
            g[i, 0], g[i, 1], g[i, 2] = knots[i, 1], knots[i, 2], s_f[i]
        else:
            g[i, 0] = g[i, 1] = g[i, 2] = np.nan
    return g


@njit(cache=True)
def _warm_rows_kernel(k0, guess, target):  # pragma: no cover - compiled
    """The caller's guesses (N, 3) that can be tried (finite, s_f > 0), their knots (k0, p1, p2, k_f)
    and lengths (1 where not usable): as :meth:`SpiralSolver._warm_start_reference`."""
    n = guess.shape[0]
    usable = np.empty(n, dtype=np.bool_)
    pp = np.empty((n, 4))
    sf = np.empty(n)
    for i in range(n):
        g0, g1, g2 = guess[i, 0], guess[i, 1], guess[i, 2]
        usable[i] = math.isfinite(g0) and math.isfinite(g1) and math.isfinite(g2) and g2 > 0
        pp[i, 0], pp[i, 1], pp[i, 2], pp[i, 3] = k0, g0, g1, target[i, 3]
        sf[i] = g2 if usable[i] else 1.0
    return usable, pp, sf


@njit(cache=True)
def _warm_keep_kernel(x, y, phi, target, chord, usable, guess, radius, heading_tol, q):  # pragma: no cover
    """The usable guesses whose end (x, y, phi) lands close to its target go into ``q``; returns the
    rows that need the table's guess: as :meth:`SpiralSolver._warm_start_reference`."""
    n = x.shape[0]
    need = np.empty(n, dtype=np.bool_)
    for i in range(n):
        close = (usable[i] and math.hypot(x[i] - target[i, 0], y[i] - target[i, 1]) < radius * max(chord[i], 1.0)
                 and abs(phi[i] - target[i, 2]) < heading_tol)
        if close:
            q[i, 0], q[i, 1], q[i, 2] = guess[i, 0], guess[i, 1], guess[i, 2]
        need[i] = not close
    return need


@njit(cache=True)
def _failed_kernel(done, sf, chord, max_ratio):  # pragma: no cover - compiled
    """Newton's failures: not done, or ``s_f`` not in ``(0, max_ratio * chord]``."""
    n = done.shape[0]
    fail = np.empty(n, dtype=np.bool_)
    for i in range(n):
        fail[i] = not done[i] or not sf[i] > 0 or sf[i] > max_ratio * chord[i]
    return fail


@njit(cache=True)
def _angles_kernel(sf, th_unit):  # pragma: no cover - compiled
    """``th = sf[:, None] * th_unit``, ``np.cos(th)`` and ``np.sin(th)`` in one pass (the same libm calls)."""
    n, q = th_unit.shape
    th = np.empty((n, q))
    c = np.empty((n, q))
    s = np.empty((n, q))
    for i in range(n):
        for j in range(q):
            t = sf[i] * th_unit[i, j]
            th[i, j] = t
            c[i, j] = math.cos(t)
            s[i, j] = math.sin(t)
    return th, c, s
