"""Table 2 of the paper (section 2), reproduced on the default house and on varied layouts.

For each layout and a few routes (depot to far aisle ends, aisle to aisle around a bed end),
traditional A* (raw grid path, the paper's baseline row) against improved A* (five directions,
Eq. 2, turning-point removal, Bézier corners): path length, total turning angle, dangerous
points (samples 0.1 m apart closer than half the width + 0.1 m to an obstacle), expanded nodes,
time, and the ratios, next to the paper's bars. Also: the normalised Eq. 2 variant, traditional
plus the same smoothing (a fairer comparison, ours), scikit-image's ``route_through_array`` and
pyastar2d on the same inflated grid as reference points, and the grid-build time.

Eq. 2 readings (``--variants``, on by default): the same routes with D in metres as printed or
normalised by the start-goal distance D0, for several beta (d(k) = twice the clearance, so
"d = the clearance" is beta / 2), and without Eq. 2; each against traditional A*'s raw path.

Run: ``.venv/bin/python benchmarks/global_planning.py`` (``--repeat N`` for timing repeats,
``--no-variants`` to skip the Eq. 2 comparison).
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace

import numpy as np

from planners.astar import AStarConfig, PlanningError, astar, prepare
from planners.global_planner import GlobalPlannerConfig, plan
from planners.grid import OccupancyGrid
from planners.smoothing import smooth
from planners.types import VehicleGeometry

PAPER = {"length": -6.3, "turning": -65.3, "danger": -100.0, "expanded": -16.9, "time": -38.7}

#: Eq. 2 readings compared by ``eq2_variants`` (the first is the default).
EQ2_VARIANTS = {
    "metres, beta 1 (default)": AStarConfig(),
    "metres, beta 0.25": AStarConfig(beta_per_m=0.25),
    "metres, beta 0.5 (= d as clearance)": AStarConfig(beta_per_m=0.5),
    "metres, beta 2": AStarConfig(beta_per_m=2.0),
    "metres, beta 5": AStarConfig(beta_per_m=5.0),
    "normalised D/D0, beta 0": AStarConfig(weight_mode="normalised", beta_per_m=0.0),
    "normalised D/D0, beta 1": AStarConfig(weight_mode="normalised"),
    "normalised D/D0, beta 2": AStarConfig(weight_mode="normalised", beta_per_m=2.0),
    "table1 sectors, metres, beta 1": AStarConfig(sectors="table1"),
    "no Eq. 2 (weight 1)": AStarConfig(dynamic_weight=False),
}


def make_layout(**kw):
    """A layout from the env's ``build_layout`` when it exists, else the same geometry here."""
    if "special" in kw:
        return SPECIAL[kw["special"]]()
    try:
        from greenspray_env.layout import Box, build_layout
    except ImportError:  # pragma: no cover - before the env's layout module exists
        return _shapely_layout(**kw)
    clutter = [Box(x, y, lx, wy, name=f"clutter{i}") for i, (x, y, lx, wy) in enumerate(kw.pop("clutter", ()))]
    return build_layout(clutter=clutter, **kw)


def _shapely_layout(n_beds=5, bed_length_m=24.0, bed_width_m=1.0, aisle_width_m=1.6,
                    headland_width_m=4.0, pillars=True, clutter=()):
    from types import SimpleNamespace

    from shapely.geometry import box

    x0, x1 = headland_width_m, headland_width_m + bed_length_m
    polys, aisles = [], []
    for i in range(n_beds + 1):
        y = aisle_width_m * (i + 0.5) + bed_width_m * i
        aisles.append(((x0, y), (x1, y)))
    for i in range(n_beds):
        y0 = aisle_width_m * (i + 1) + bed_width_m * i
        polys.append(box(x0, y0, x1, y0 + bed_width_m))
        if pillars:
            for px in (x0 - 1.0, x1 + 1.0):
                polys.append(box(px - 0.15, y0 + 0.35, px + 0.15, y0 + 0.65))
    for x, y, lx, wy in clutter:
        polys.append(box(x - lx / 2, y - wy / 2, x + lx / 2, y + wy / 2))
    width = n_beds * bed_width_m + (n_beds + 1) * aisle_width_m
    return SimpleNamespace(bounds_m=(0.0, 0.0, x1 + headland_width_m, width),
                           obstacle_polygons=lambda: polys, aisle_centrelines=lambda: aisles)


def _walled(kind: str, n_beds: int = 5, aisle_width_m: float = 1.6):
    """Houses that make the five-direction search dead-end (ours): ``serpentine`` (beds joined
    alternately to the west and east walls, one lane winding through) and ``dead-end`` (aisles 1-3
    walled off at their east end)."""
    from types import SimpleNamespace

    from shapely.geometry import box

    base = _shapely_layout(n_beds=n_beds, aisle_width_m=aisle_width_m, pillars=False)
    x_end = base.bounds_m[2]
    polys = []
    for i, b in enumerate(base.obstacle_polygons()):
        bx0, by0, bx1, by1 = b.bounds
        polys.append(box(0.0, by0, bx1, by1) if kind == "serpentine" and i % 2 == 0 else
                     box(bx0, by0, x_end, by1) if kind == "serpentine" else b)
    if kind == "dead-end":
        for (_, y), (x1, _) in base.aisle_centrelines()[1:4]:
            polys.append(box(x1 - 0.3, y - 0.5 * aisle_width_m, x1, y + 0.5 * aisle_width_m))
    return SimpleNamespace(bounds_m=base.bounds_m, obstacle_polygons=lambda: polys,
                           aisle_centrelines=base.aisle_centrelines)


#: layouts built here rather than by the env's build_layout
SPECIAL = {"serpentine": lambda: _walled("serpentine"), "serpentine, 3 beds 2.0 m": lambda: _walled("serpentine", 3, 2.0),
           "dead-end aisles": lambda: _walled("dead-end")}

LAYOUTS = {
    "default house": {},
    "3 beds": {"n_beds": 3},
    "8 beds": {"n_beds": 8},
    "narrow aisles 1.3 m": {"aisle_width_m": 1.3},
    "wide aisles 2.2 m": {"aisle_width_m": 2.2},
    "no pillars": {"pillars": False},
    "short beds 12 m": {"bed_length_m": 12.0},
    "narrow headlands 3 m": {"headland_width_m": 3.0},
    "wide beds 1.6 m": {"bed_width_m": 1.6},
    "clutter in headlands": {"clutter": ((2.0, 5.0, 0.8, 0.6), (30.0, 9.0, 0.6, 0.6), (1.5, 10.5, 0.6, 0.8))},
    "clutter in aisles": {"clutter": ((14.0, 6.0, 0.4, 0.3), (20.0, 3.4, 0.4, 0.3))},
    "2 beds, 2.0 m aisles": {"n_beds": 2, "aisle_width_m": 2.0},
    **{name: {"special": name} for name in SPECIAL},
}


def routes(layout) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Depot to far aisle ends, and aisle to aisle around a bed end (ours)."""
    a = layout.aisle_centrelines()
    (x0, _), (x1, _) = a[0]
    depot = (2.0, a[0][0][1])
    out = [
        (depot, (x1 - 1.0, a[-1][0][1])),  # depot -> far end of the last aisle
        (depot, (x1 - 1.0, a[len(a) // 2][0][1])),  # depot -> far end of a middle aisle
        ((x0 + 0.5 * (x1 - x0), a[1][0][1]), (x0 + 0.5 * (x1 - x0), a[2][0][1])),  # around a bed end
    ]
    return out


def _ratio(new: float, old: float) -> float:
    return 100.0 * (new - old) / old if old else (0.0 if new == old else float("inf"))


def _pyastar2d_call(grid: OccupancyGrid, start, goal, inflation: float):
    """A function running pyastar2d once on the same inflated grid (its arrays made beforehand), or
    None where pyastar2d is not installed."""
    try:
        import pyastar2d
    except ImportError:
        return None
    free = ~grid.inflated(inflation)
    s = tuple(int(v) for v in grid.world_to_cell(np.array(start))[::-1])
    g = tuple(int(v) for v in grid.world_to_cell(np.array(goal))[::-1])
    w = np.where(free, 1.0, np.inf).astype(np.float32)
    return lambda: pyastar2d.astar_path(w, s, g, allow_diagonal=True)


def _timed(f) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def _pyastar2d_s(grid: OccupancyGrid, start, goal, inflation: float, repeat: int) -> float | None:
    """pyastar2d's median time (s) on the same inflated grid, run ``repeat`` times in a row, or None
    where it is not installed."""
    call = _pyastar2d_call(grid, start, goal, inflation)
    return None if call is None else statistics.median(_timed(call) for _ in range(repeat))


def _reference_solvers(grid: OccupancyGrid, start, goal, inflation: float, repeat: int) -> dict[str, str]:
    free = ~grid.inflated(inflation)
    s = tuple(int(v) for v in grid.world_to_cell(np.array(start))[::-1])
    g = tuple(int(v) for v in grid.world_to_cell(np.array(goal))[::-1])
    out = {}
    try:
        from skimage.graph import route_through_array
    except ImportError:
        out["skimage route_through_array"] = "not installed (pip install -e '.[bench]')"
    else:
        cost = np.where(free, 1.0, np.inf)
        ts = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            route_through_array(cost, s, g, fully_connected=True, geometric=True)
            ts.append(time.perf_counter() - t0)
        out["skimage route_through_array"] = f"{1e3 * statistics.median(ts):.2f} ms"
    t_py = _pyastar2d_s(grid, start, goal, inflation, repeat)
    out["pyastar2d"] = "not installed (pip install -e '.[bench]')" if t_py is None else f"{1e3 * t_py:.2f} ms"
    return out


def eq2_variants(vehicle: VehicleGeometry) -> None:
    """Each Eq. 2 reading against traditional A* (raw path) on every layout and route."""
    print("Eq. 2 readings, improved (full pipeline) vs traditional raw path, over all routes:")
    print(f"  {'variant':36s} {'length':>7s} {'median':>7s} {'longer':>6s} {'turning':>8s} {'dng=0':>6s} "
          f"{'expanded':>8s} {'infeas':>6s} {'vs T+sm':>7s}")
    cases = []
    for kw in LAYOUTS.values():
        layout = make_layout(**kw)
        grid = OccupancyGrid.from_layout(layout)
        space = prepare(grid, vehicle.half_width_m)
        for start, goal in routes(layout):
            try:
                trad = plan(grid, start, goal, "traditional", GlobalPlannerConfig(), vehicle, space)
            except PlanningError:
                continue
            cases.append((grid, space, start, goal, trad))
    for name, a_cfg in EQ2_VARIANTS.items():
        cfg = GlobalPlannerConfig(astar=a_cfg)
        r_len, r_turn, r_exp, r_tsm, zero, bad = [], [], [], [], 0, 0
        for grid, space, start, goal, trad in cases:
            imp = plan(grid, start, goal, "improved", cfg, vehicle, space)
            m, t = imp.smoothed_metrics, trad.raw_metrics
            r_len.append(_ratio(m.length_m, t.length_m))
            r_turn.append(_ratio(m.turning_deg, t.turning_deg))
            r_exp.append(_ratio(imp.expanded_nodes, trad.expanded_nodes))
            r_tsm.append(_ratio(m.length_m, trad.smoothed_metrics.length_m))
            zero += m.dangerous_points == 0
            bad += imp.smoothing.infeasible_corners
        print(f"  {name:36s} {statistics.mean(r_len):+6.1f}% {statistics.median(r_len):+6.1f}% "
              f"{sum(r > 0.5 for r in r_len):3d}/{len(cases):<2d} {statistics.mean(r_turn):+7.1f}% "
              f"{zero:3d}/{len(cases):<2d} {statistics.mean(r_exp):+7.1f}% {bad:6d} {statistics.mean(r_tsm):+6.1f}%")
    print("  (length/turning/expanded: mean ratio; median: of length; longer: routes > 0.5% longer than "
          "traditional; infeas: corners left infeasible; vs T+sm: length vs traditional + the same smoothing)")


def _print_pyastar2d_ratios(py_ratios: list[tuple[float, str, int, bool, float, float]]) -> None:
    """The whole pipeline over pyastar2d's search: over every route, then apart where the completeness
    fallback ran (its check search alone is a full eight-direction search, about pyastar2d's work)."""
    if py_ratios:
        worst = max(py_ratios)
        within = sum(r[0] <= 2.0 for r in py_ratios)
        print(f"  whole pipeline (improved A* + smoothing) over pyastar2d's search on the same grid: median "
              f"{statistics.median(r[0] for r in py_ratios):.2f}x, max {worst[0]:.2f}x ({worst[1]} route "
              f"{worst[2]}); within 2x on {within}/{len(py_ratios)} routes (issue 17: every route)")
        for ran, label in ((False, "without the completeness fallback"), (True, "where the fallback ran")):
            part = sorted((r for r in py_ratios if r[3] == ran), reverse=True)
            if part:
                over = ", ".join(f"{n} {k} {r:.2f}x" for r, n, k, *_ in part if r > 2.0) or "none"
                print(f"    {label} ({len(part)} routes): median {statistics.median(r[0] for r in part):.2f}x, "
                      f"within 2x on {sum(r[0] <= 2.0 for r in part)}; over 2x: {over}")
                search, smooth_, trad = ([r[4] for r in part], [r[0] - r[4] for r in part], [r[5] for r in part])
                print(f"      of which the search {statistics.median(search):.2f}x ({min(search):.2f}-{max(search):.2f}), "
                      f"the smoothing {statistics.median(smooth_):.2f}x ({min(smooth_):.2f}-{max(smooth_):.2f}); "
                      f"traditional A* alone {statistics.median(trad):.2f}x ({min(trad):.2f}-{max(trad):.2f}) "
                      "(medians and ranges over these routes, in pyastar2d's search time)")
    else:
        print("  pyastar2d not installed (pip install -e '.[bench]'): no pipeline / pyastar2d ratios")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=15, help="timing repeats per route (median)")
    ap.add_argument("--no-variants", action="store_true", help="skip the Eq. 2 readings")
    args = ap.parse_args()
    vehicle = VehicleGeometry()
    cfg = GlobalPlannerConfig()
    cfg_norm = replace(cfg, astar=replace(cfg.astar, weight_mode="normalised"))
    rows = []
    print(f"{'layout':24s} {'route':>5s} | {'len T':>6s} {'len I':>6s} {'turn T':>6s} {'turn I':>6s} "
          f"{'dng T':>5s} {'dng I':>5s} {'exp T':>6s} {'exp I':>5s} {'fb':>4s} {'ms T':>6s} {'ms I':>5s} "
          f"| {'T+sm len':>8s} {'turn':>5s} {'dng':>4s} | norm: {'exp':>5s} {'len':>6s} {'dng':>4s} "
          f"| {'raw I/T':>7s} {'pipe T':>6s} {'pipe I':>6s} {'pyA*':>5s} {'I/pyA*':>6s}")
    default_timings = []
    default_split = []
    # per route: the pipeline over pyastar2d's search, layout, route, whether the fallback ran, the
    # improved search alone and traditional A*'s search over pyastar2d's
    py_ratios: list[tuple[float, str, int, bool, float, float]] = []
    grid_times = {}
    for name, kw in LAYOUTS.items():
        layout = make_layout(**kw)
        t0 = time.perf_counter()
        grid = OccupancyGrid.from_layout(layout)
        grid_times[name] = time.perf_counter() - t0
        space = prepare(grid, vehicle.half_width_m)
        for k, (start, goal) in enumerate(routes(layout)):
            try:
                trad = plan(grid, start, goal, "traditional", cfg, vehicle, space)
                imp = plan(grid, start, goal, "improved", cfg, vehicle, space)
                nrm = plan(grid, start, goal, "improved", cfg_norm, vehicle, space)
            except PlanningError as e:
                print(f"{name:24s} {k:5d} | no path: {e}")
                continue
            t_ms = [trad.search_time_s]
            t_pipe = [trad.total_time_s]
            i_ms = [imp.total_time_s]
            i_search = [imp.search_time_s]
            py_call = _pyastar2d_call(grid, start, goal, vehicle.half_width_m)
            py_ms = [] if py_call is None else [_timed(py_call)]
            for _ in range(args.repeat - 1):
                r_t = plan(grid, start, goal, "traditional", cfg, vehicle, space)
                t_ms.append(r_t.search_time_s)
                t_pipe.append(r_t.total_time_s)
                r = plan(grid, start, goal, "improved", cfg, vehicle, space)
                i_ms.append(r.total_time_s)
                i_search.append(r.search_time_s)
                if py_call is not None:
                    # in the same loop, after the same work (plan()'s checks and metrics run after
                    # its timed part): both searches start from the same state of the caches
                    py_ms.append(_timed(py_call))
            tt, ti = statistics.median(t_ms), statistics.median(i_ms)
            t_py = statistics.median(py_ms) if py_ms else None
            if t_py:
                py_ratios.append((ti / t_py, name, k, imp.fallback_expansions > 0,
                                  statistics.median(i_search) / t_py, tt / t_py))
            raw_ratio = imp.raw_metrics.length_m / trad.raw_metrics.length_m
            if name == "default house":
                default_timings.extend(i_ms)
                default_split.append((k, statistics.median(i_search), ti))
            rt, ri = trad.table2_row(), imp.table2_row()
            ts = trad.smoothed_metrics
            print(f"{name:24s} {k:5d} | {rt['length_m']:6.2f} {ri['length_m']:6.2f} {rt['turning_deg']:6.0f} "
                  f"{ri['turning_deg']:6.0f} {rt['dangerous_points']:5.0f} {ri['dangerous_points']:5.0f} "
                  f"{rt['expanded_nodes']:6.0f} {ri['expanded_nodes']:5.0f} {imp.fallback_expansions:4d} "
                  f"{1e3 * tt:6.2f} {1e3 * ti:5.2f} | {ts.length_m:8.2f} {ts.turning_deg:5.0f} "
                  f"{ts.dangerous_points:4d} | norm: {nrm.expanded_nodes:5d} {nrm.smoothed_metrics.length_m:6.2f} "
                  f"{nrm.smoothed_metrics.dangerous_points:4d} | {raw_ratio:7.3f} "
                  f"{1e3 * statistics.median(t_pipe):6.2f} {1e3 * ti:6.2f} "
                  + (f"{1e3 * t_py:5.2f} {ti / t_py:6.2f}" if t_py else f"{'-':>5s} {'-':>6s}")
                  + (f"  [infeasible corners: {imp.smoothing.infeasible_corners}]"
                     if imp.smoothing.infeasible_corners else ""))
            rows.append({
                "length": _ratio(ri["length_m"], rt["length_m"]),
                "turning": _ratio(ri["turning_deg"], rt["turning_deg"]),
                "danger": _ratio(ri["dangerous_points"], rt["dangerous_points"]),
                "danger_zero": ri["dangerous_points"] == 0,
                "expanded": _ratio(ri["expanded_nodes"], rt["expanded_nodes"]),
                "expanded_norm": _ratio(nrm.expanded_nodes, rt["expanded_nodes"]),
                "time": _ratio(ti, tt),
                "time_search": _ratio(statistics.median(i_search), tt),
                "length_vs_tsm": _ratio(ri["length_m"], ts.length_m),
                "raw_ratio": raw_ratio,
                "fallback": imp.fallback_expansions > 0,
                "layout": name,
            })
    print()
    print(f"Ratios improved vs traditional, mean over {len(rows)} routes on {len(LAYOUTS)} layouts (paper's bar):")
    for key, label in (("length", "path length"), ("turning", "turning angle"),
                       ("expanded", "expanded nodes"), ("time", "time (improved incl. smoothing)")):
        vals = [r[key] for r in rows]
        print(f"  {label:34s} {statistics.mean(vals):+7.1f}%  (median {statistics.median(vals):+7.1f}%, "
              f"paper {PAPER[key]:+.1f}%)")
    finite = [r["danger"] for r in rows if np.isfinite(r["danger"])]
    print(f"  {'dangerous points':34s} {statistics.mean(finite):+7.1f}%  "
          f"(improved at 0 on {sum(r['danger_zero'] for r in rows)}/{len(rows)} routes; paper: to 0)")
    print(f"  {'time, improved search alone':34s} {statistics.mean(r['time_search'] for r in rows):+7.1f}%  "
          f"(median {statistics.median(r['time_search'] for r in rows):+7.1f}%)")
    print(f"  {'expanded nodes, normalised Eq. 2':34s} {statistics.mean(r['expanded_norm'] for r in rows):+7.1f}%")
    print(f"  {'length vs traditional + smoothing':34s} {statistics.mean(r['length_vs_tsm'] for r in rows):+7.1f}%")
    fb = [r for r in rows if r["fallback"]]
    worst = max(rows, key=lambda r: r["raw_ratio"])
    print(f"  raw path length improved / traditional: max {worst['raw_ratio']:.3f} ({worst['layout']}); "
          f"where the completeness fallback ran ({len(fb)} routes): max "
          f"{max((r['raw_ratio'] for r in fb), default=float('nan')):.3f} (bound 1.10)")
    _print_pyastar2d_ratios(py_ratios)
    print("  (columns raw I/T: improved raw length over traditional's; pipe T / pipe I: the whole pipeline,"
          " search + smoothing, in ms, the time the stack pays)")
    print()
    print("Grid build (from_layout, 0.1 m): " + ", ".join(
        f"{k}: {1e3 * v:.1f} ms" for k, v in list(grid_times.items())[:3]) + ", ...")
    layout = make_layout()
    grid = OccupancyGrid.from_layout(layout)
    space0 = prepare(grid, vehicle.half_width_m)
    start, goal = routes(layout)[0]
    t0 = time.perf_counter()
    for _ in range(args.repeat):
        plan(grid, start, goal, "improved", cfg, vehicle)
    cold = (time.perf_counter() - t0) / args.repeat
    med = statistics.median(default_timings)
    print(f"Default house, improved A* + smoothing: median wall {1e3 * med:.2f} ms over its routes with a "
          f"prepared grid (target 5 ms: {'met' if med < 0.005 else 'NOT met'}); "
          f"route 0 with grid preparation inside plan(): {1e3 * cold:.2f} ms")
    cpu = []
    for start_k, goal_k in routes(layout):  # thread CPU time: robust to other load on the machine
        ts = []
        for _ in range(args.repeat):
            c0 = time.thread_time()
            res = astar(grid, start_k, goal_k, cfg.astar, vehicle, space0)
            smooth(grid, res.xy_m, vehicle, cfg.smoothing)
            ts.append(time.thread_time() - c0)
        cpu.append(statistics.median(ts))
    print(f"  thread CPU time, improved A* + smoothing: median {1e3 * statistics.median(cpu):.2f} ms over the routes "
          f"({', '.join(f'{1e3 * c:.2f}' for c in cpu)} ms; target 5 ms: "
          f"{'met' if statistics.median(cpu) < 0.005 else 'NOT met'})")
    print("  per route (median wall): " + "; ".join(
        f"route {k}: {1e3 * t_tot:.2f} ms (A* {1e3 * t_s:.2f} + smoothing {1e3 * (t_tot - t_s):.2f})"
        for k, t_s, t_tot in default_split))
    print(f"Reference solvers on the default house's inflated grid, route 0 (grid {grid.shape[1]} x {grid.shape[0]}):")
    for k, v in _reference_solvers(grid, start, goal, vehicle.half_width_m, args.repeat).items():
        print(f"  {k:28s} {v}")
    trad = plan(grid, start, goal, "traditional", cfg, vehicle)
    print(f"  {'ours, traditional A* search':28s} {1e3 * trad.search_time_s:.2f} ms "
          f"(expanded {trad.expanded_nodes})")
    if not args.no_variants:
        print()
        eq2_variants(vehicle)


if __name__ == "__main__":
    main()
