"""Local planning benchmark: time per planning cycle, and the spiral solver's convergence sweep.

Timing: ``LatticePlanner.plan`` with the default 21 candidates (7 offsets x 3 horizons) in closed
loop at 10 Hz (the cart moves along the chosen trajectory at the planner's speed limit, perfect
tracking), with obstacles: a 4 m headland with a tray in the grid, a standing clutter object and a
person crossing ahead; and a 1.6 m aisle with a person walking toward the cart. The drive is
recorded once, then ``plan`` is timed on the recorded inputs, warm (one planner object across the
cycles, as the stack uses it) and cold (``reset()`` before every call), in ``--repeats`` passes:
the wall time of the first pass, the per-cycle minimum wall time over the passes, and the
per-cycle minimum CPU time of the planning thread (which other processes on a shared machine do
not inflate) are printed. Target: median under 2 ms per cycle.

Sweep: end states at distance 1-10 m, lateral 0-2 m, heading 0-60 degrees from a straight start,
end-point and heading errors checked by an independent dense Simpson integration of the returned
coefficients; convergence on the targets an independent scipy solver finds feasible within the
steering limit and within k_max = 1/8 m^-1.

Run: ``.venv/bin/python benchmarks/local_planning.py [--cycles N] [--quick]``
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np
from scipy.optimize import least_squares
from shapely.geometry import box

from planners.grid import OccupancyGrid
from planners.lattice import LatticePlanner
from planners.spiral import SpiralSolver
from planners.types import CartState, Path, PerceivedObject, VehicleGeometry

GEO = VehicleGeometry()
DT = 0.1


def _straight(y: float, x0: float, x1: float) -> Path:
    n = int(round((x1 - x0) / 0.1)) + 1
    return Path.from_xy(np.column_stack([np.linspace(x0, x1, n), np.full(n, y)]))


def _headland_scene():
    walls = [box(-1, -1, 41, 0), box(-1, 4, 41, 5)]
    tray = box(11.75, 1.75, 12.25, 2.25)
    grid = OccupancyGrid.from_polygons(walls + [tray], (-1.0, -1.0, 41.0, 5.0), 0.1)

    def objects(t: float) -> list[PerceivedObject]:
        return [
            PerceivedObject(x_m=20.0, y_m=1.2, length_m=0.5, width_m=0.5, kind="clutter"),
            PerceivedObject(x_m=26.0, y_m=-0.5 + 0.8 * t if t < 10 else 7.5, vy_mps=0.8 if t < 10 else 0.0,
                            radius_m=0.3, length_m=0.6, width_m=0.6),
        ]

    return grid, _straight(2.0, 0.0, 38.0), objects, CartState(2.0, 2.0, 0.0, 4 / 3.6)


def _aisle_scene():
    beds = [box(0, -1.0, 40, 0.0), box(0, 1.6, 40, 2.6)]
    grid = OccupancyGrid.from_polygons(beds, (0.0, -1.0, 40.0, 2.6), 0.1)

    def objects(t: float) -> list[PerceivedObject]:
        # walks toward the cart, stands from t = 8 s, walks away from t = 20 s
        if t < 8.0:
            x, vx = 25.0 - 0.8 * t, -0.8
        elif t < 20.0:
            x, vx = 18.6, 0.0
        else:
            x, vx = 18.6 + 0.8 * (t - 20.0), 0.8
        return [PerceivedObject(x_m=x, y_m=0.8, vx_mps=vx, radius_m=0.3, length_m=0.6, width_m=0.6)]

    return grid, _straight(0.8, 0.0, 38.0), objects, CartState(2.0, 0.8, 0.0, 4 / 3.6)


def _closed_loop(scene, cycles: int) -> tuple[list, dict]:
    """Drive the scene once; returns the per-cycle inputs (state, objects) and a summary."""
    grid, ref, objects, state = scene
    planner = LatticePlanner()
    inputs = []
    n_cand = set()
    feasible = 0
    t = 0.0
    for _ in range(cycles):
        objs = objects(t)
        inputs.append((state, objs))
        plan = planner.plan(state, ref, objs, grid)
        n_cand.add(len(plan.candidates))
        feasible += plan.feasible
        if plan.trajectory is None:
            break
        v = state.speed_mps
        lim = plan.speed
        v_new = float(np.clip(lim.limit_mps, v - lim.decel_mps2 * DT, v + GEO.max_accel_mps2 * DT))
        traj = plan.trajectory
        s = min(0.5 * (v + v_new) * DT, traj.length_m)
        state = CartState(float(np.interp(s, traj.s_m, traj.x_m)), float(np.interp(s, traj.s_m, traj.y_m)),
                          float(np.interp(s, traj.s_m, np.unwrap(traj.heading_rad))), max(v_new, 0.0),
                          math.atan(float(np.interp(s, traj.s_m, traj.curvature_per_m)) * GEO.wheelbase_m))
        t += DT
    return inputs, {"candidates": sorted(n_cand), "feasible": feasible, "cycles": len(inputs), "end_x": state.x_m}


def _time_cycles(scene, inputs, cold: bool, repeats: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time ``plan`` on the recorded inputs, in ms: wall time of the first pass, per-cycle minimum
    wall time over the repeats, and per-cycle minimum CPU time of this thread over the repeats.

    On a shared machine the wall time includes waiting for a core; the thread's CPU time does not
    (``time.thread_time``), so it is the figure that says what the planner costs. All are printed.
    """
    grid, ref, _, _ = scene
    walls, cpus = [], []
    for _ in range(repeats):
        planner = LatticePlanner()
        wall, cpu = [], []
        for state, objs in inputs:
            if cold:
                planner.reset()
            c0 = time.thread_time()
            t0 = time.perf_counter()
            planner.plan(state, ref, objs, grid)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.thread_time() - c0)
        walls.append(wall)
        cpus.append(cpu)
    w = np.array(walls) * 1e3
    c = np.array(cpus) * 1e3
    return w[0], w.min(axis=0), c.min(axis=0)


def _dense_end(a, b, c, d, sf, n=4001):
    s = np.linspace(0.0, sf, n)
    phi = a * s + b * s**2 / 2 + c * s**3 / 3 + d * s**4 / 4
    w = np.ones(n)
    w[1:-1:2] = 4
    w[2:-1:2] = 2
    h = sf / (n - 1)
    return h / 3 * np.sum(w * np.cos(phi)), h / 3 * np.sum(w * np.sin(phi)), phi[-1]


def _reference_peak(xf, yf, hf):
    """Independent scipy solve on the raw (b, c, d, s_f); peak |k| of its spiral (inf: none found)."""

    def res(p):
        b, c, d, sf = p
        s = np.linspace(0.0, sf, 401)
        phi = b * s**2 / 2 + c * s**3 / 3 + d * s**4 / 4
        w = np.ones(401)
        w[1:-1:2] = 4
        w[2:-1:2] = 2
        h = sf / 400
        return [h / 3 * np.sum(w * np.cos(phi)) - xf, h / 3 * np.sum(w * np.sin(phi)) - yf, phi[-1] - hf,
                b * sf + c * sf**2 + d * sf**3]

    chord = math.hypot(xf, yf)
    for scale in (1.0, 1.2, 1.6):
        sf0 = chord * scale * (1 + hf**2 / 5)
        sol = least_squares(res, [hf / sf0**2, 0.0, 0.0, sf0], bounds=([-50, -50, -50, 0.05], [50, 50, 50, 3 * chord]),
                            xtol=1e-12, ftol=1e-12, gtol=1e-12)
        if np.max(np.abs(sol.fun)) < 1e-7:
            b, c, d, sf = sol.x
            s = np.linspace(0, sf, 2001)
            return float(np.max(np.abs(b * s + c * s**2 + d * s**3)))
    return math.inf


def _sweep(quick: bool):
    xs = np.linspace(1, 10, 10)
    ys = np.linspace(0, 2, 9)
    hs = np.radians(np.linspace(0, 60, 13))
    goals = np.array([[x, y, h, 0.0] for x in xs for y in ys for h in hs])
    solver = SpiralSolver()
    t0 = time.perf_counter()
    res = solver.solve((0.0, 0.0, 0.0, 0.0), goals)
    t_solve = time.perf_counter() - t0
    ok = np.flatnonzero(res.converged)
    pos_err, head_err = [], []
    for i in ok:
        x, y, h = _dense_end(res.a[i], res.b[i], res.c[i], res.d[i], res.s_f_m[i])
        pos_err.append(math.hypot(x - goals[i, 0], y - goals[i, 1]))
        head_err.append(abs(math.degrees(h - goals[i, 2])))
    out = {
        "targets": len(goals), "converged": len(ok), "solve_ms": t_solve * 1e3,
        "pos_err_max_mm": 1e3 * max(pos_err), "pos_err_median_mm": 1e3 * float(np.median(pos_err)),
        "head_err_max_deg": max(head_err), "iterations_mean": float(res.iterations.mean()),
    }
    # the feasible subset, as an independent solver judges it (a coarser grid unless --quick)
    sub = goals if not quick else goals[::7]
    sub_idx = np.arange(len(goals)) if not quick else np.arange(0, len(goals), 7)
    peaks = np.array([_reference_peak(*g[:3]) for g in sub])
    for name, bound in (("steering limit", GEO.max_curvature_per_m), ("k_max 1/8", 1 / 8)):
        feas = sub_idx[peaks <= bound]
        out[f"feasible[{name}]"] = (len(feas), int(res.converged[feas].sum()), len(sub))
    return out


def _row(name, ms):
    return (f"{name:<50} {len(ms):>6} {np.median(ms):>9.3f} {np.percentile(ms, 95):>9.3f} "
            f"{ms.mean():>9.3f} {ms.max():>9.3f}")


def _calibration_us() -> float:
    """Cost of one small numpy operation here (an add on a 21 x 51 array), min of 5 x 2000: a
    yardstick for how busy the machine was (about 1 us on an idle core of this machine)."""
    a = np.random.default_rng(0).random((21, 51))
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(2000):
            a + a  # noqa: B018
        best = min(best, (time.perf_counter() - t0) / 2000)
    return best * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=300, help="planning cycles per closed-loop scene")
    ap.add_argument("--repeats", type=int, default=3, help="timing passes over the recorded cycles")
    ap.add_argument("--quick", action="store_true", help="feasibility check on a subset of the sweep")
    args = ap.parse_args()

    print(f"local planning benchmark  ({platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cpus, numpy {np.__version__}, load {os.getloadavg()[0]:.2f}, "
          f"one small numpy op {_calibration_us():.2f} us)")
    LatticePlanner()  # build the warm-start table once before timing (also timed below)
    t0 = time.perf_counter()
    SpiralSolver()
    t_table = (time.perf_counter() - t0) * 1e3
    print(f"spiral warm-start table built in {t_table:.1f} ms (once per planner)\n")

    print(f"{'per planning cycle, ms':<50} {'cycles':>6} {'median':>9} {'p95':>9} {'mean':>9} {'max':>9}")
    all_first, all_min, all_cpu = [], [], []
    for name, make in (("headland: tray, clutter, crossing", _headland_scene),
                       ("aisle: oncoming person, stop, go", _aisle_scene)):
        scene = make()
        inputs, info = _closed_loop(scene, args.cycles)
        for cold in (False, True):
            first, best, cpu = _time_cycles(scene, inputs, cold, args.repeats)
            tag = "cold" if cold else "warm"
            print(_row(f"{name} ({tag}, wall, 1st pass)", first))
            print(_row(f"{name} ({tag}, wall, min of {args.repeats})", best))
            print(_row(f"{name} ({tag}, CPU, min of {args.repeats})", cpu))
            if not cold:
                all_first.append(first)
                all_min.append(best)
                all_cpu.append(cpu)
        print(f"    candidates per cycle {info['candidates']}, feasible in {info['feasible']}/{info['cycles']} "
              f"cycles, cart reached x = {info['end_x']:.1f} m")
    print()
    for label, arrs in (("wall, 1st pass", all_first), (f"wall, per-cycle min of {args.repeats}", all_min),
                        (f"CPU, per-cycle min of {args.repeats}", all_cpu)):
        arr = np.concatenate(arrs)
        med = float(np.median(arr))
        verdict = "meets" if med < 2.0 else "MISSES"
        print(f"all warm cycles, {label:<28} median {med:7.3f} ms, p95 {np.percentile(arr, 95):7.3f} ms "
              f"-> {verdict} the 2 ms median target")
    print(f"(load average after timing: {os.getloadavg()[0]:.2f}; one small numpy op "
          f"{_calibration_us():.2f} us)")

    sw = _sweep(args.quick)
    print("\nspiral sweep (distance 1-10 m, lateral 0-2 m, heading 0-60 deg, straight start and end)")
    print(f"  converged            {sw['converged']}/{sw['targets']} ({100 * sw['converged'] / sw['targets']:.1f}%) "
          f"in one vectorised solve of {sw['solve_ms']:.1f} ms, {sw['iterations_mean']:.2f} Newton iterations mean")
    print(f"  end-point error      max {sw['pos_err_max_mm']:.3f} mm, median {sw['pos_err_median_mm']:.3f} mm "
          "(independent dense Simpson check)")
    print(f"  heading error        max {sw['head_err_max_deg']:.4f} deg")
    for key in ("feasible[steering limit]", "feasible[k_max 1/8]"):
        n_feas, n_conv, n_sub = sw[key]
        print(f"  {key:<21}{n_conv}/{n_feas} feasible targets converged (of {n_sub} checked by scipy)")


if __name__ == "__main__":
    main()
