"""Linear MPC steering, one of the Fig 10 comparison controllers.

:class:`MPC` (form ours): the same linearised kinematic bicycle in path coordinates, discretised
in arc length with a fixed stage length ``ds`` (``e_{k+1} = e_k + ds e_psi_k + ds^2/2 (kappa_k -
kappa_ref_k)``, ``e_psi_{k+1} = e_psi_k + ds (kappa_k - kappa_ref_k)``), input the path curvature
``kappa_k = tan(delta_k) / L``. In arc length the matrices do not depend on speed, so the QP is
set up once in OSQP and each step only its vectors change (``q``, ``l``, ``u``), with warm start.
Bounds: ``|kappa_k| <= tan(delta_max) / L`` is exactly ``|delta_k| <= delta_max``; the first
input lies in ``[tan(delta_now - r dt), tan(delta_now + r dt)] / L``, exactly the steering-rate
bound over one control period; later stages bound ``|kappa_k - kappa_{k-1}| <= r (ds / v) / L``,
a conservative image of the rate bound (``|d delta / d kappa| <= L``). Cost: lateral and
heading error, curvature away from the reference's, and curvature change. The returned angle is
clamped into both bounds (it already satisfies them up to the solver's tolerance); if OSQP
reports no solution, the previous plan shifted by one stage is used (``MPC.diagnostics``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import osqp
import scipy.sparse as sp

from planners.control.base import check_state, wrap_angle
from planners.control.cursor import PathCursor
from planners.types import CartState, Path, VehicleGeometry
from planners.validation import check_fields

__all__ = ["MPC", "MPCConfig", "MPCDiagnostics"]


@dataclass(frozen=True)
class MPCConfig:
    """Linear MPC in arc length; the paper names MPC only, so all values are ours."""

    horizon_steps: int = 25  # N (ours)
    stage_length_m: float = 0.1  # ds (ours): ~one control period of travel at cruise
    lateral_weight_per_m2: float = 1.0  # (ours)
    heading_weight_per_rad2: float = 0.5  # (ours)
    terminal_weight_factor: float = 5.0  # terminal state weight over the stage weight (ours)
    curvature_weight_m2: float = 0.05  # on kappa - kappa_ref (ours)
    curvature_change_weight_m2: float = 0.5  # on kappa_k - kappa_{k-1} (ours)
    control_period_s: float = 0.1  # time the first input is held (ours: 10 Hz control)
    min_speed_mps: float = 0.1  # speed used for the rate bound below this (ours)
    eps_abs: float = 1e-5  # OSQP tolerances (ours)
    eps_rel: float = 1e-5
    max_iter: int = 400
    check_termination_iters: int = 5  # OSQP checks convergence this often (ours; warm starts
    # usually converge within the first check)
    search_window: int = 50  # (ours)

    def __post_init__(self) -> None:
        # real, finite numbers, each problem named with its value (the other weights >= 0)
        check_fields(self, positive=("stage_length_m", "lateral_weight_per_m2", "control_period_s",
                                     "min_speed_mps", "eps_abs", "eps_rel", "curvature_weight_m2"),
                     counts=("horizon_steps", "max_iter", "search_window", "check_termination_iters"))
        if self.horizon_steps < 2:
            raise ValueError(f"invalid MPCConfig: horizon_steps={self.horizon_steps!r} must be a whole number >= 2")


@dataclass
class MPCDiagnostics:
    """What the last MPC solve did (for tests and benchmarks)."""

    status: str = ""
    iterations: int = 0
    used_fallback: bool = False
    raw_steer_rad: float = math.nan  # the QP's first input, before the final clamp
    planned_curvature_per_m: np.ndarray = field(default_factory=lambda: np.zeros(0))


class MPC:
    """Linear MPC with steering-angle and steering-rate bounds, one OSQP problem warm-started."""

    def __init__(
        self, config: MPCConfig | None = None, geometry: VehicleGeometry | None = None
    ) -> None:
        self.config = config or MPCConfig()
        self.geometry = geometry or VehicleGeometry()
        c = self.config
        g = self.geometry
        self._cursor = PathCursor(c.search_window)
        self._L = g.wheelbase_m
        self._dmax = g.max_steer_rad
        self._rate = g.max_steer_rate_radps
        self._kmax = math.tan(g.max_steer_rad) / g.wheelbase_m
        n_h = c.horizon_steps
        self._n_h = n_h
        self._ds = c.stage_length_m
        self._offsets = c.stage_length_m * np.arange(n_h)
        self.diagnostics = MPCDiagnostics()
        self._build()

    # variables z = [e_0..e_N, psi_0..psi_N, kappa_0..kappa_{N-1}]
    def _build(self) -> None:
        c = self.config
        n_h = self._n_h
        ds = self._ds
        nx = n_h + 1
        self._ie = 0
        self._ip = nx
        self._ik = 2 * nx
        nz = 2 * nx + n_h
        # cost 1/2 z' P z + q' z
        w_e = np.full(nx, c.lateral_weight_per_m2)
        w_p = np.full(nx, c.heading_weight_per_rad2)
        w_e[0] = w_p[0] = 0.0
        w_e[-1] *= c.terminal_weight_factor
        w_p[-1] *= c.terminal_weight_factor
        rd = c.curvature_change_weight_m2
        diag_k = np.full(n_h, c.curvature_weight_m2 + 2.0 * rd)
        diag_k[-1] -= rd  # the last input has one change term after it fewer
        p_kk = sp.diags([2.0 * diag_k, np.full(n_h - 1, -2.0 * rd)], [0, 1])
        p_mat = sp.block_diag([sp.diags(2.0 * w_e), sp.diags(2.0 * w_p), p_kk], format="csc")
        p_mat = sp.triu(p_mat, format="csc")
        # dynamics: x_{k+1} - A x_k - B kappa_k = -B kappa_ref_k
        rows: list[int] = []
        cols: list[int] = []
        vals: list[float] = []

        def put(r: int, col: int, val: float) -> None:
            rows.append(r)
            cols.append(col)
            vals.append(val)

        b_e = 0.5 * ds * ds
        b_p = ds
        # rows 0..1: initial state; rows 2..: dynamics, e then psi per stage
        put(0, self._ie, 1.0)
        put(1, self._ip, 1.0)
        for k in range(n_h):
            re = 2 + 2 * k
            rp = re + 1
            put(re, self._ie + k + 1, 1.0)
            put(re, self._ie + k, -1.0)
            put(re, self._ip + k, -ds)
            put(re, self._ik + k, -b_e)
            put(rp, self._ip + k + 1, 1.0)
            put(rp, self._ip + k, -1.0)
            put(rp, self._ik + k, -b_p)
        n_eq = 2 + 2 * n_h
        # curvature bounds, then curvature-change bounds for k >= 1
        for k in range(n_h):
            put(n_eq + k, self._ik + k, 1.0)
        n_rate0 = n_eq + n_h
        for k in range(1, n_h):
            put(n_rate0 + k - 1, self._ik + k, 1.0)
            put(n_rate0 + k - 1, self._ik + k - 1, -1.0)
        m = n_rate0 + n_h - 1
        a_mat = sp.csc_matrix((vals, (rows, cols)), shape=(m, nz))
        self._b_e = b_e
        self._b_p = b_p
        self._n_eq = n_eq
        self._n_rate0 = n_rate0
        self._q = np.zeros(nz)
        self._l = np.zeros(m)
        self._u = np.zeros(m)
        self._l[n_eq:n_rate0] = -self._kmax
        self._u[n_eq:n_rate0] = self._kmax
        self._solver = osqp.OSQP()
        self._solver.setup(
            p_mat, self._q, a_mat, self._l, self._u,
            verbose=False, warm_starting=True, polishing=False,
            eps_abs=c.eps_abs, eps_rel=c.eps_rel, max_iter=c.max_iter,
            check_termination=c.check_termination_iters,
        )
        self._nz = nz
        self._m = m
        self._prev_plan: np.ndarray | None = None

    def reset(self) -> None:
        self._cursor.clear()
        self._solver.warm_start(x=np.zeros(self._nz), y=np.zeros(self._m))
        self._prev_plan = None
        self.diagnostics = MPCDiagnostics()

    def steer(self, state: CartState, path: Path) -> float:
        x, y, h, v, d_now = check_state(state)
        cur = self._cursor
        if path is not cur.path:
            cur.bind(path, x, y)
        s0, e, hp, _ = cur.project(x, y)
        c = self.config
        n_h = self._n_h
        k_ref = np.interp(s0 + self._offsets, cur.s_arr, cur.k_arr)
        # bounds on the first input: the exact steering-rate window over one control period
        step = self._rate * c.control_period_s
        dmax = self._dmax
        d_now = min(max(d_now, -dmax), dmax)
        lo_d = max(d_now - step, -dmax)
        hi_d = min(d_now + step, dmax)
        lo_k = math.tan(lo_d) / self._L
        hi_k = math.tan(hi_d) / self._L
        k_now = math.tan(d_now) / self._L
        l = self._l
        u = self._u
        q = self._q
        e_psi = wrap_angle(h - hp)
        l[0] = u[0] = e
        l[1] = u[1] = e_psi
        l[2:self._n_eq:2] = -self._b_e * k_ref
        l[3:self._n_eq:2] = -self._b_p * k_ref
        u[2:self._n_eq] = l[2:self._n_eq]
        n0 = self._n_eq
        l[n0] = lo_k
        u[n0] = hi_k
        dk = self._rate * (self._ds / max(abs(v), c.min_speed_mps)) / self._L
        l[self._n_rate0:] = -dk
        u[self._n_rate0:] = dk
        ik = self._ik
        q[ik:] = -2.0 * c.curvature_weight_m2 * k_ref
        q[ik] -= 2.0 * c.curvature_change_weight_m2 * k_now
        self._solver.update(q=q, l=l, u=u)
        res = self._solver.solve(raise_error=False)
        status = res.info.status_val
        diag = MPCDiagnostics(status=str(res.info.status), iterations=int(res.info.iter))
        if status == 1 or status == 2:  # solved / solved inaccurate
            plan = res.x[ik:ik + n_h]
            kappa = float(plan[0])
            self._prev_plan = plan.copy()
        elif self._prev_plan is not None and len(self._prev_plan) > 1:
            # keep the previous plan, shifted by one stage
            plan = np.r_[self._prev_plan[1:], self._prev_plan[-1]]
            kappa = float(plan[0])
            self._prev_plan = plan
            diag.used_fallback = True
        else:
            plan = k_ref.copy()
            kappa = float(k_ref[0])
            diag.used_fallback = True
        delta = math.atan(self._L * kappa)
        diag.raw_steer_rad = delta
        diag.planned_curvature_per_m = plan
        self.diagnostics = diag
        # the final clamp: the QP already holds these up to its tolerance
        if delta > hi_d:
            return hi_d
        if delta < lo_d:
            return lo_d
        return delta
