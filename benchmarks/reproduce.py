"""The paper, claim by claim: writes ``docs/REPRODUCTION.md`` and its figures from the code as it is.

One row per quantitative claim of Zhou et al. (Vehicles 2025): Table 2's three rows, the Fig 5
text's nodes and time, the section 2 summary, the abstract's node and efficiency figures, Fig 10's
claims, each section 5 scenario's threshold and timing, the section 6 conclusions and Table 3's
limits. Each row gives the paper's figure, ours on the paper's setting (for section 2: the
project's reading of the paper's map, the ``route`` scenario's house, depot to the far end of
aisle 4, 35.3 m of route against Table 2's 36.22 m; for Fig 10: the lane change at 4 km/h; for
section 5: seed 0 of the bundled scenario), ours over a breadth of cases (the layouts x routes of
``benchmarks/global_planning.py``; the seven tracking cases of ``benchmarks/tracking.py``;
seeds of each scenario), for the section 5 and 6 rows and Table 3's also the procedural test
split (the six actor templates on test layouts 0-9, seed 0; scenarios/procedural.py), a verdict
and the reason, measured.

Verdicts (computed here, never written by hand):

* ``reproduced``: the paper's figure holds under the reading docs/SPEC.md gives it. A ratio holds
  when ours has the paper's sign and lies within max(1.5 percentage points, a quarter of the
  paper's figure) of it (a larger improvement than the paper's is a different figure, not a
  reproduction); a threshold or timing when it lies within the stated band;
* ``reproduced under a stated reading``: it holds only under another reading, which the row names
  (for example the improved search's time alone instead of the whole pipeline's);
* ``not reproduced``: under none of the readings tried.

Run: ``PYTHONPATH=. .venv/bin/python benchmarks/reproduce.py`` (under a minute on 2 cores);
``--quick`` runs a few cases of each part (for the tests; its figures are not the report's);
``--out DIR`` writes ``DIR/REPRODUCTION.md`` and ``DIR/figures/repro/`` (default: ``docs``);
``--commit REV`` names the commit for a run from ``git archive`` (no ``.git`` there).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path as FsPath
from typing import Any

import numpy as np

sys.path.insert(0, str(FsPath(__file__).resolve().parent))  # the sibling benchmarks

import global_planning as gp  # noqa: E402
import tracking as tb  # noqa: E402

from planners.astar import AStarConfig, PlanningError, astar, prepare  # noqa: E402
from planners.global_planner import GlobalPlannerConfig, PlanResult, plan  # noqa: E402
from planners.grid import OccupancyGrid  # noqa: E402
from planners.smoothing import smooth  # noqa: E402
from planners.types import VehicleGeometry  # noqa: E402

ROOT = FsPath(__file__).resolve().parents[1]
SPEC_PATH = ROOT / "docs" / "SPEC.md"

REPRODUCED = "reproduced"
READING = "reproduced under a stated reading"
NOT = "not reproduced"
VERDICTS = (REPRODUCED, READING, NOT)

# ---------------------------------------------------------------------------------------- claims


@dataclass
class Claim:
    """One quantitative claim of the paper and what the code makes of it."""

    key: str
    source: str  # where the paper says it
    claim: str  # what it says, in words
    paper: str  # its figure
    ours: str  # ours on the paper's setting
    breadth: str  # ours over the breadth of cases
    verdict: str
    reason: str  # why, with the measured figures
    figure: str  # file name under figures/repro/
    reading: str = ""  # the reading under which it holds (READING)
    spec: tuple[str, ...] = ()  # headings of docs/SPEC.md whose declared deviations bear on it
    procedural: str = "-"

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"claim {self.key}: verdict {self.verdict!r} is not one of {VERDICTS}")


def judge(readings: Sequence[tuple[str, bool]]) -> tuple[str, str]:
    """The verdict from (reading, holds) pairs, the paper's reading (SPEC.md's) first."""
    if readings and readings[0][1]:
        return REPRODUCED, ""
    for label, ok in readings[1:]:
        if ok:
            return READING, label
    return NOT, ""


def ratio_holds(ours_pct: float, paper_pct: float) -> bool:
    """Same sign as the paper's and within max(1.5 pp, |paper| / 4) of it."""
    if not math.isfinite(ours_pct):
        return False
    if paper_pct != 0 and math.copysign(1.0, ours_pct) != math.copysign(1.0, paper_pct):
        return False
    return abs(ours_pct - paper_pct) <= max(1.5, 0.25 * abs(paper_pct))


def pct(new: float, old: float) -> float:
    return gp._ratio(new, old)


def fmt_pct(v: float) -> str:
    return f"{v:+.1f}%" if math.isfinite(v) else "n/a"


def slug(heading: str) -> str:
    """GitHub's anchor for a Markdown heading."""
    s = heading.strip().lower()
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def spec_headings() -> list[str]:
    return [ln[3:].strip() for ln in SPEC_PATH.read_text().splitlines() if ln.startswith("## ")]


SPEC_GLOBAL = "Global planning (section 2)"
SPEC_LOCAL = "Local planning (section 3)"
SPEC_CONTROL = "Control (section 4)"
SPEC_SCEN = "The six scenarios of section 5, plus two"
SPEC_CART = "The cart (Table 5, Table 4, section 5)"
SPEC_FRAMES = "Frames and units"
SPEC_EVAL = "Evaluation"

# ------------------------------------------------------------------------------ global planning


@dataclass
class RouteCase:
    """Every figure of one route that the section 2 rows use."""

    layout: str
    route: int
    trad: PlanResult
    imp: PlanResult
    five: PlanResult  # five directions, no Eq. 2 (pruning alone)
    t_trad_search_s: float
    t_trad_total_s: float
    t_imp_search_s: float
    t_imp_total_s: float
    variants: dict[str, PlanResult] = field(default_factory=dict)
    start_weight: float = math.nan  # Eq. 2's weight at the start, as configured

    def row(self) -> dict[str, float]:
        t, i, f = self.trad.raw_metrics, self.imp.smoothed_metrics, self.five.raw_metrics
        ts = self.trad.smoothed_metrics
        return {
            "length": pct(i.length_m, t.length_m),
            "turning": pct(i.turning_deg, t.turning_deg),
            "danger": pct(i.dangerous_points, t.dangerous_points),
            "danger_zero": float(i.dangerous_points == 0),
            "expanded": pct(self.imp.expanded_nodes, self.trad.expanded_nodes),
            "time_pipeline": pct(self.t_imp_total_s, self.t_trad_search_s),
            "time_search": pct(self.t_imp_search_s, self.t_trad_search_s),
            "time_pipelines": pct(self.t_imp_total_s, self.t_trad_total_s),
            "length_pruning": pct(f.length_m, t.length_m),
            "length_search": pct(self.imp.raw_metrics.length_m, t.length_m),
            "length_smoothing": pct(ts.length_m, t.length_m),
            "length_vs_tsm": pct(i.length_m, ts.length_m),
            "turning_smoothing": pct(ts.turning_deg, t.turning_deg),
            "cells": pct(len(self.imp.raw.xy), len(self.trad.raw.xy)),
            "turn_points": pct(self.imp.smoothing.n_turning_points, self.trad.smoothing.n_turning_points),
            "anchors": pct(len(self.imp.smoothing.anchors_xy), len(self.trad.raw.xy)),
        }


def _eq2_weight(grid: OccupancyGrid, start, goal, a: AStarConfig) -> float:
    d0 = float(np.hypot(*(np.asarray(goal) - np.asarray(start))))
    d = 2.0 * float(grid.clearance_at(np.asarray([start], dtype=float))[0])
    big_d = 1.0 if a.weight_mode == "normalised" else d0
    return 1.0 + big_d / (1.0 + a.beta_per_m * d)


def _cpu_times(grid, start, goal, a: AStarConfig, cfg: GlobalPlannerConfig, vehicle: VehicleGeometry, space,
               repeat: int) -> tuple[float, float]:
    """Median thread CPU time of the search and of search + smoothing (what plan() runs before its
    metrics), so that other load on the machine stays out of the ratios."""
    ts, tt = [], []
    for _ in range(repeat):
        c0 = time.thread_time()
        res = astar(grid, start, goal, a, vehicle, space)
        c1 = time.thread_time()
        smooth(grid, res.xy_m, vehicle, cfg.smoothing)
        c2 = time.thread_time()
        ts.append(c1 - c0)
        tt.append(c2 - c0)
    return statistics.median(ts), statistics.median(tt)


def plan_route(name: str, k: int, grid, space, start, goal, variants: dict[str, AStarConfig],
               repeat: int, vehicle: VehicleGeometry) -> RouteCase:
    cfg = GlobalPlannerConfig()
    five_cfg = replace(cfg, astar=replace(cfg.astar, dynamic_weight=False))
    trad = plan(grid, start, goal, "traditional", cfg, vehicle, space)
    imp = plan(grid, start, goal, "improved", cfg, vehicle, space)
    five = plan(grid, start, goal, "improved", five_cfg, vehicle, space)
    ts, tt = _cpu_times(grid, start, goal, replace(cfg.astar, method="traditional"), cfg, vehicle, space, repeat)
    is_, it = _cpu_times(grid, start, goal, cfg.astar, cfg, vehicle, space, repeat)
    case = RouteCase(name, k, trad, imp, five, ts, tt, is_, it,
                     start_weight=_eq2_weight(grid, start, goal, cfg.astar))
    for vname, a in variants.items():
        case.variants[vname] = plan(grid, start, goal, "improved", GlobalPlannerConfig(astar=a), vehicle, space)
    return case


def paper_map():
    """The project's reading of the paper's map: the route scenario's house, start and goal."""
    from scenarios import load

    sc = load("route")
    return sc.layout, tuple(float(v) for v in sc.route.xy[0]), tuple(float(v) for v in sc.route.xy[-1])


def run_global(quick: bool, log: Callable[[str], None]) -> dict[str, Any]:
    vehicle = VehicleGeometry()
    variants = dict(gp.EQ2_VARIANTS)
    if quick:
        variants = {k: v for k, v in variants.items() if k.startswith(("metres, beta 1", "normalised D/D0, beta 1",
                                                                         "no Eq. 2"))}
    repeat = 1 if quick else 5
    layout, start, goal = paper_map()
    grid = OccupancyGrid.from_layout(layout)
    space = prepare(grid, vehicle.half_width_m)
    plan(grid, start, goal, "improved", GlobalPlannerConfig(), vehicle, space)  # compile the kernels first
    map_case = plan_route("paper's map (route)", 0, grid, space, start, goal, variants, repeat, vehicle)
    log(f"  paper's map: {map_case.trad.raw_metrics.length_m:.2f} -> {map_case.imp.smoothed_metrics.length_m:.2f} m")
    cases: list[RouteCase] = []
    skipped: list[str] = []
    layouts = list(gp.LAYOUTS.items())
    if quick:
        layouts = layouts[:2]
    for name, kw in layouts:
        lay = gp.make_layout(**kw)
        g = OccupancyGrid.from_layout(lay)
        sp = prepare(g, vehicle.half_width_m)
        rts = gp.routes(lay)[:1] if quick else gp.routes(lay)
        for k, (s, e) in enumerate(rts):
            try:
                cases.append(plan_route(name, k, g, sp, s, e, variants, 1 if quick else 3, vehicle))
            except PlanningError as err:
                skipped.append(f"{name} route {k}: {err}")
        log(f"  layout {name}: {len(cases)} routes so far")
    return {"map": map_case, "map_grid": grid, "map_layout": layout, "cases": cases, "skipped": skipped,
            "variants": list(variants), "n_layouts": len(layouts)}


def _mean(cases: Sequence[RouteCase], key: str) -> float:
    vals = [c.row()[key] for c in cases if math.isfinite(c.row()[key])]
    return statistics.mean(vals) if vals else math.nan


def _median(cases: Sequence[RouteCase], key: str) -> float:
    vals = [c.row()[key] for c in cases if math.isfinite(c.row()[key])]
    return statistics.median(vals) if vals else math.nan


def global_claims(g: dict[str, Any]) -> list[Claim]:  # noqa: C901 - one row after another
    m: RouteCase = g["map"]
    cs: list[RouteCase] = g["cases"]
    n = len(cs)
    where = f"{n} routes on {g['n_layouts']} layouts"
    mr = m.row()
    t, i = m.trad.raw_metrics, m.imp.smoothed_metrics
    vr = {name: (pct(r.expanded_nodes, m.trad.expanded_nodes), pct(r.smoothed_metrics.length_m, t.length_m))
          for name, r in m.variants.items()}

    def vmean(name: str, what: str) -> float:
        if what == "expanded":
            vals = [pct(c.variants[name].expanded_nodes, c.trad.expanded_nodes) for c in cs]
        else:
            vals = [pct(c.variants[name].smoothed_metrics.length_m, c.trad.raw_metrics.length_m) for c in cs]
        return statistics.mean(vals) if vals else math.nan

    length_reason = (
        f"Measured on the paper's map: five-direction pruning alone (no Eq. 2, raw path) changes the raw "
        f"length by {fmt_pct(mr['length_pruning'])}, the improved search (pruning + Eq. 2) by "
        f"{fmt_pct(mr['length_search'])}; smoothing alone (traditional A* + the same turning-point removal "
        f"and Bezier corners) by {fmt_pct(mr['length_smoothing'])}; the whole improved pipeline ends "
        f"{fmt_pct(mr['length_vs_tsm'])} against traditional + smoothing. Over {where}: pruning alone "
        f"{fmt_pct(_mean(cs, 'length_pruning'))}, smoothing alone {fmt_pct(_mean(cs, 'length_smoothing'))} "
        f"(on axis-aligned aisles an octile grid path is already nearly as short as the straight links, "
        f"so smoothing can hardly shorten it), improved pipeline against traditional + smoothing "
        f"{fmt_pct(_mean(cs, 'length_vs_tsm'))}. A shortening of 4-6% needs a baseline path with "
        f"zig-zags, which traditional A* with octile costs and tie-breaking towards the goal does not make "
        f"here (the Eq. 2 variants table below gives each reading's length)."
    )
    claims: list[Claim] = []
    # Table 2: length
    p_len = pct(34.72, 36.22)
    readings = [("paper's map, traditional raw vs improved pipeline", ratio_holds(mr["length"], p_len)),
                ("improved pipeline vs traditional + the same smoothing", ratio_holds(mr["length_vs_tsm"], p_len))]
    readings += [(f"Eq. 2 as '{k}'", ratio_holds(v[1], p_len)) for k, v in vr.items()]
    v, rd = judge(readings)
    claims.append(Claim(
        "T2-length", "Table 2", "path length, traditional -> improved A*, on the paper's map",
        f"36.22 -> 34.72 m ({fmt_pct(p_len)})",
        f"{t.length_m:.2f} -> {i.length_m:.2f} m ({fmt_pct(mr['length'])})",
        f"mean {fmt_pct(_mean(cs, 'length'))}, median {fmt_pct(_median(cs, 'length'))} ({where})",
        v, length_reason, "table2.png", rd, (SPEC_GLOBAL,)))
    # Table 2: turning
    p_turn = pct(237.68, 658.0)
    v, rd = judge([("paper's map", ratio_holds(mr["turning"], p_turn))])
    claims.append(Claim(
        "T2-turning", "Table 2", "total turning angle, traditional -> improved",
        f"658 -> 237.68 deg ({fmt_pct(p_turn)})",
        f"{t.turning_deg:.0f} -> {i.turning_deg:.0f} deg ({fmt_pct(mr['turning'])})",
        f"mean {fmt_pct(_mean(cs, 'turning'))}, median {fmt_pct(_median(cs, 'turning'))} ({where})",
        v, f"Turning is the sum of absolute heading changes along the path's samples (SPEC.md). Smoothing alone "
           f"(traditional + smoothing) gives {fmt_pct(mr['turning_smoothing'])} on the map and "
           f"{fmt_pct(_mean(cs, 'turning_smoothing'))} over {where}: the reduction comes from turning-point "
           f"removal and Bezier corners, not from the search.",
        "table2.png", rd, (SPEC_GLOBAL,)))
    # Table 2: collisions
    zero_all = sum(c.imp.smoothed_metrics.dangerous_points == 0 for c in cs)
    v, rd = judge([("paper's map, 'collisions' as dangerous points (SPEC.md)", i.dangerous_points == 0 and t.dangerous_points > 0)])
    claims.append(Claim(
        "T2-collisions", "Table 2", "number of collisions, traditional -> improved",
        "57 -> 0", f"{t.dangerous_points} -> {i.dangerous_points} dangerous points",
        f"improved at 0 on {zero_all}/{n} routes; mean {fmt_pct(_mean(cs, 'danger'))}",
        v, "The paper does not define a collision of a planned path; SPEC.md reads it as 'dangerous points': "
           "path samples 0.1 m apart closer to an obstacle than half the cart's width + 0.1 m. Traditional A* "
           "on the grid inflated by the half-width hugs bed corners, so its raw path has many; the improved "
           "pipeline's smoothed corners are checked against the footprint. "
           + (f"Routes where the improved path keeps some: {n - zero_all} (see the per-layout table)."
              if zero_all < n else ""),
        "table2.png", rd, (SPEC_GLOBAL,)))
    # Fig 5 text: nodes
    p_nodes = pct(23, 31)
    cells_t, cells_i = len(m.trad.raw.xy), len(m.imp.raw.xy)
    tp_t, tp_i = m.trad.smoothing.n_turning_points, m.imp.smoothing.n_turning_points
    an_t, an_i = len(m.trad.smoothing.anchors_xy), len(m.imp.smoothing.anchors_xy)
    def nodes_hold(new: int, old: int) -> bool:  # the ratio, and counts of the paper's magnitude (31)
        return ratio_holds(pct(new, old), p_nodes) and 15 <= old <= 62

    readings = [("expanded nodes", nodes_hold(m.imp.expanded_nodes, m.trad.expanded_nodes)),
                ("nodes on the raw path (cells)", nodes_hold(cells_i, cells_t)),
                ("turning points of the raw path", nodes_hold(tp_i, tp_t)),
                ("path vertices after turning-point removal", nodes_hold(an_i, an_t))]
    v, rd = judge(readings)
    min_cells = int(math.ceil(t.length_m / (0.1 * math.sqrt(2.0))))
    claims.append(Claim(
        "F5-nodes", "Fig 5 text", "path expansion nodes, traditional -> improved",
        f"31 -> 23 ({fmt_pct(p_nodes)})",
        f"expanded {m.trad.expanded_nodes} -> {m.imp.expanded_nodes} ({fmt_pct(mr['expanded'])}); "
        f"path cells {cells_t} -> {cells_i}; turning points {tp_t} -> {tp_i}; vertices after removal "
        f"{an_t} -> {an_i}",
        f"expanded: mean {fmt_pct(_mean(cs, 'expanded'))}, median {fmt_pct(_median(cs, 'expanded'))}; "
        f"turning points: mean {fmt_pct(_mean(cs, 'turn_points'))}",
        v, f"31 cannot be expansions on a fine grid: a {t.length_m:.1f} m path on our 0.1 m grid has at least "
           f"{min_cells} cells, each expanded once; 31 nodes over 36 m means cells of about 1.2 m (the cart's "
           f"length), and the paper gives no resolution. We tried four readings of 'node' (expanded, path "
           f"cells, turning points, vertices after turning-point removal); a reading holds when its ratio "
           f"does and its traditional count is of the paper's magnitude (15-62). "
           f"Expansions fall far more than the paper's because Eq. 2's weight is large: "
           f"1 + D/(1 + beta d) = {m.start_weight:.1f} at the start of the map's route (D in metres, as "
           f"printed, beta = 1/m, d = twice the clearance), so the search is nearly greedy.",
        "fig5_map.png", rd, (SPEC_GLOBAL,)))
    # Fig 5 text: time
    p_time = pct(0.109, 0.176)
    readings = [("improved pipeline (search + smoothing) vs traditional search, as Table 2's rows (SPEC.md)",
                 ratio_holds(mr["time_pipeline"], p_time)),
                ("improved search alone vs traditional search", ratio_holds(mr["time_search"], p_time)),
                ("both pipelines (each with smoothing)", ratio_holds(mr["time_pipelines"], p_time)),
                ("direction only: the improved pipeline takes less time than the traditional search on the "
                 "paper's map (time ratios depend on the implementation and the machine)", mr["time_pipeline"] < 0)]
    v, rd = judge(readings)
    faster_map = "faster" if mr["time_pipeline"] < 0 else "slower"
    slower_n = sum(c.row()["time_pipeline"] > 0 for c in cs)
    claims.append(Claim(
        "F5-time", "Fig 5 text", "planning time, traditional -> improved",
        f"0.176 -> 0.109 s ({fmt_pct(p_time)})",
        f"traditional search {1e3 * m.t_trad_search_s:.1f} ms; improved search {1e3 * m.t_imp_search_s:.1f} ms "
        f"({fmt_pct(mr['time_search'])}), improved search + smoothing {1e3 * m.t_imp_total_s:.1f} ms "
        f"({fmt_pct(mr['time_pipeline'])}); traditional + smoothing {1e3 * m.t_trad_total_s:.1f} ms",
        f"pipeline vs search: mean {fmt_pct(_mean(cs, 'time_pipeline'))}, median "
        f"{fmt_pct(_median(cs, 'time_pipeline'))}; search alone: mean {fmt_pct(_mean(cs, 'time_search'))}",
        v, f"Median thread CPU times on this machine (the absolute figures depend on it; the ratios are what compare). "
           f"The paper's text credits the dynamic weight for the time saved and says turning-point removal "
           f"shortens the smoothing that follows. Here the improved search is faster than the traditional one "
           f"(fewer expansions: {fmt_pct(mr['expanded'])} on the map), and the smoothing that follows it "
           f"(turning-point removal, Bezier corners checked against the footprint) costs "
           f"{1e3 * (m.t_imp_total_s - m.t_imp_search_s):.1f} ms on the map: the whole improved pipeline is "
           f"{faster_map} than the traditional search there, and slower on {slower_n} of the {n} routes, where "
           f"the traditional search is short (a few ms) and the smoothing is not.",
        "table2.png", rd, (SPEC_GLOBAL,)))
    # Section 2 summary (averages)
    for key, paper_v, label in (("length", -6.3, "average path length"), ("turning", -65.3, "path (turning) angle")):
        ours_v = _mean(cs, key)
        readings = [(f"mean over {where}", ratio_holds(ours_v, paper_v)),
                    (f"median over {where}", ratio_holds(_median(cs, key), paper_v))]
        if key == "length":
            readings.append(("vs traditional + the same smoothing", ratio_holds(_mean(cs, "length_vs_tsm"), paper_v)))
            readings += [(f"Eq. 2 as '{k}'", ratio_holds(vmean(k, "length"), paper_v)) for k in g["variants"]]
        v, rd = judge(readings)
        claims.append(Claim(
            f"S2-{key}", "Section 2 summary", f"{label}, improved vs traditional (averages)",
            fmt_pct(paper_v), f"{fmt_pct(mr[key])} on the paper's map",
            f"mean {fmt_pct(ours_v)}, median {fmt_pct(_median(cs, key))} ({where})",
            v, length_reason if key == "length" else claims[1].reason, "table2.png", rd, (SPEC_GLOBAL,)))
    v, rd = judge([(f"improved at 0 dangerous points on every route of {where}", zero_all == n),
                   ("improved at 0 on >= 90% of the routes and on the paper's map",
                    zero_all >= 0.9 * n and i.dangerous_points == 0)])
    claims.append(Claim(
        "S2-collisions", "Section 2 summary", "dangerous collisions, improved vs traditional", "-100%",
        f"{fmt_pct(pct(i.dangerous_points, t.dangerous_points))} on the paper's map",
        f"improved at 0 on {zero_all}/{n} routes; mean {fmt_pct(_mean(cs, 'danger'))}",
        v, claims[2].reason, "table2.png", rd, (SPEC_GLOBAL,)))
    # Abstract: node expansion
    readings = [(f"expanded nodes, mean over {where}", ratio_holds(_mean(cs, "expanded"), -16.93)),
                ("expanded nodes on the paper's map", ratio_holds(mr["expanded"], -16.93))]
    readings += [(f"Eq. 2 as '{k}', mean over the routes", ratio_holds(vmean(k, "expanded"), -16.93)) for k in g["variants"]]
    v, rd = judge(readings)
    claims.append(Claim(
        "ABS-nodes", "Abstract", "node expansion reduced", "-16.93%",
        f"{fmt_pct(mr['expanded'])} ({m.trad.expanded_nodes} -> {m.imp.expanded_nodes})",
        f"mean {fmt_pct(_mean(cs, 'expanded'))}, median {fmt_pct(_median(cs, 'expanded'))} ({where})",
        v, f"Eq. 2 with D in metres makes the heuristic weight {m.start_weight:.1f} at the map's start: the "
           f"search runs nearly greedy and expands far fewer nodes than the paper's -16.93%. The Eq. 2 variants "
           f"table below gives every reading: with D normalised by the start-goal distance the weight stays in "
           f"[1, 2]; without Eq. 2 only the five-direction pruning acts.",
        "eq2_variants.png", rd, (SPEC_GLOBAL,)))
    # Abstract: planning efficiency
    readings = [(f"time saved, improved pipeline vs traditional search, mean over {where}",
                 ratio_holds(-_mean(cs, "time_pipeline"), 38.7)),
                (f"time saved, improved search alone vs traditional search, mean over {where}",
                 ratio_holds(-_mean(cs, "time_search"), 38.7)),
                ("time saved, search alone, on the paper's map", ratio_holds(-mr["time_search"], 38.7))]
    v, rd = judge(readings)
    claims.append(Claim(
        "ABS-efficiency", "Abstract", "planning efficiency improved (read: planning time saved)", "+38.7%",
        f"time saved: pipeline {fmt_pct(-mr['time_pipeline'])}, search alone {fmt_pct(-mr['time_search'])}",
        f"time saved: pipeline mean {fmt_pct(-_mean(cs, 'time_pipeline'))} (median "
        f"{fmt_pct(-_median(cs, 'time_pipeline'))}); search alone mean {fmt_pct(-_mean(cs, 'time_search'))} "
        f"(median {fmt_pct(-_median(cs, 'time_search'))})",
        v, "The abstract's +38.7% matches the Fig 5 text's time (0.176 -> 0.109 s is -38.1%), so it is read as "
           "time saved. Table 2's improved row is the whole pipeline (SPEC.md), whose time includes smoothing; "
           "the search alone is the like-for-like comparison with traditional A*'s search, and what a "
           "reading favourable to the paper would use. See F5-time for what the smoothing costs.",
        "table2.png", rd, (SPEC_GLOBAL,)))
    return claims


# ---------------------------------------------------------------------------------------- Fig 10

TRACKERS = ("pure_pursuit", "stanley", "lqr", "mpc")
PP_FF = "pure_pursuit_ff"
LABEL = {"pure_pursuit": "pure pursuit", "stanley": "Stanley", "lqr": "LQR", "mpc": "MPC",
         PP_FF: "pure pursuit + curvature feed-forward"}


def _tracker(name: str, lookahead_m: float | None = None):
    from planners.control import PurePursuit, PurePursuitConfig, make_tracker

    if lookahead_m is not None:
        return PurePursuit(PurePursuitConfig(lookahead_gain_s=0.0, lookahead_offset_m=lookahead_m,
                                             lookahead_min_m=lookahead_m, lookahead_max_m=lookahead_m))
    if name == PP_FF:
        return make_tracker("pure_pursuit", config=PurePursuitConfig(curvature_feedforward=True))
    return make_tracker(name)


@dataclass
class TrackRun:
    scenario: str
    controller: str
    e_max_m: float
    e_rms_m: float
    settle_m: float
    steer_max_deg: float
    rate_max_degps: float
    t_med_s: float
    dist_m: np.ndarray
    err_m: np.ndarray
    steer_deg: np.ndarray


def track(sc: tb.Scenario, name: str, repeat: int, lookahead_m: float | None = None) -> TrackRun | None:
    from planners.tracking_sim import simulate
    from planners.types import CartState

    ctrl = _tracker(name, lookahead_m)
    if ctrl is None:
        return None
    window = None if sc.local_window_m is None else tb._window_fn(sc.path, sc.local_window_m)
    res = simulate(ctrl, sc.path, sc.start, sc.speed_mps, path_for_step=window)
    t_med = math.nan
    if repeat > 0:
        states = [CartState(*v) for v in zip(res.x_m.tolist(), res.y_m.tolist(), res.heading_rad.tolist(),
                                             res.speed_mps.tolist(), res.steer_rad.tolist(), strict=True)]
        paths = [sc.path if window is None else window(k, st) for k, st in enumerate(states)]
        best = math.inf
        for _ in range(repeat):
            c = _tracker(name, lookahead_m)
            ts = []
            for st, p in zip(states, paths, strict=True):
                t0 = time.perf_counter_ns()
                c.steer(st, p)
                ts.append(time.perf_counter_ns() - t0)
            best = min(best, float(np.median(ts)) * 1e-9)
        t_med = best
    dist = np.r_[0.0, np.cumsum(res.speed_mps[:-1] * tb.CONTROL_DT_S)]
    return TrackRun(sc.name, name, res.max_abs_lateral_error_m, res.rms_lateral_error_m, tb._settle_m(res),
                    math.degrees(res.peak_steer_rad), math.degrees(res.peak_steer_rate_radps(tb.CONTROL_DT_S)),
                    t_med, dist, res.lateral_error_m.copy(), np.degrees(res.steer_cmd_rad))


LANE = "lane change 1 m, 4 km/h"
UTURN = "headland U-turn, 2 km/h"
OFFSET = "offset 0.5 m 15 deg, 4 km/h"
SWEEP_M = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.96, 1.1, 1.2, 1.4, 1.6)


def run_tracking(quick: bool, log: Callable[[str], None]) -> dict[str, Any]:
    scs = tb.scenarios()
    if quick:
        scs = [s for s in scs if s.name in (LANE, UTURN, OFFSET)]
    repeat = 1 if quick else 3
    runs: dict[tuple[str, str], TrackRun] = {}
    for sc in scs:
        for name in (*TRACKERS, PP_FF):
            r = track(sc, name, repeat)
            if r is not None:
                runs[(sc.name, name)] = r
        log(f"  tracking: {sc.name}")
    sweep: dict[float, dict[str, TrackRun]] = {}
    by_name = {s.name: s for s in scs}
    for ld in (SWEEP_M[1::3] if quick else SWEEP_M):
        sweep[ld] = {n: track(by_name[n], "pure_pursuit", 0, ld) for n in (LANE, UTURN, OFFSET)}
    log("  tracking: look-ahead sweep")
    from planners.control import PurePursuitConfig, adaptive_lookahead_m

    return {"runs": runs, "scenarios": [s.name for s in scs], "sweep": sweep,
            "default_ld": adaptive_lookahead_m(tb.CRUISE_MPS, PurePursuitConfig()),
            "default_ld_turn": adaptive_lookahead_m(tb.TURN_MPS, PurePursuitConfig()),
            "has_ff": any(k[1] == PP_FF for k in runs)}


def _rank(runs, scen: str, who: str, attr: str) -> int | None:
    """1 = best of ``who`` against Stanley, LQR and MPC on ``attr`` (smaller is better)."""
    me = runs.get((scen, who))
    if me is None or not math.isfinite(getattr(me, attr)) and not math.isinf(getattr(me, attr)):
        return None
    mine = getattr(me, attr)
    others = [getattr(runs[(scen, n)], attr) for n in TRACKERS[1:] if (scen, n) in runs]
    return 1 + sum(o < mine - 1e-12 for o in others)


def tracking_claims(tr: dict[str, Any]) -> list[Claim]:
    runs, scs = tr["runs"], tr["scenarios"]
    ld = tr["default_ld"]
    lane_scen = LANE
    claims = []
    spec = (SPEC_CONTROL,)
    ff_note = ("" if tr["has_ff"] else " The feed-forward variant is not in this code (no "
               "PurePursuitConfig.curvature_feedforward), so that reading was not tried.")

    def fmt(attr: str, unit: str, scale: float = 1.0, scen: str = lane_scen) -> str:
        parts = []
        for n in (*TRACKERS, PP_FF):
            r = runs.get((scen, n))
            if r is not None:
                val = getattr(r, attr) * scale
                parts.append(f"{LABEL[n] if n != PP_FF else 'PP+FF'} {val:.3g}{unit}" if math.isfinite(val)
                             else f"{LABEL[n] if n != PP_FF else 'PP+FF'} never")
        return "; ".join(parts)

    def breadth(attr: str) -> str:
        ok = [s for s in scs if _rank(runs, s, "pure_pursuit", attr) is not None]
        first = sum(_rank(runs, s, "pure_pursuit", attr) == 1 for s in ok)
        last = sum(_rank(runs, s, "pure_pursuit", attr) == 4 for s in ok)
        ff = [s for s in ok if _rank(runs, s, PP_FF, attr) is not None]
        ff_first = sum(_rank(runs, s, PP_FF, attr) == 1 for s in ff)
        out = f"pure pursuit first in {first}, last in {last} of {len(ok)} cases"
        if ff:
            out += f"; with feed-forward first in {ff_first} of {len(ff)}"
        return out

    sw = tr["sweep"]
    lds = sorted(sw)
    never = [f"{x:.2f}" for x in lds if not math.isfinite(sw[x][OFFSET].settle_m)]
    lo, hi = lds[0], lds[-1]
    sweep_trade = (f"from {lo:.2f} m to {hi:.2f} m of look-ahead the lane change's max error goes "
                   f"{sw[lo][LANE].e_max_m:.3f} -> {sw[hi][LANE].e_max_m:.3f} m and its peak steering rate "
                   f"{sw[lo][LANE].rate_max_degps:.0f} -> {sw[hi][LANE].rate_max_degps:.0f} deg/s; "
                   + (f"at {', '.join(never)} m it never settles from the offset start" if never
                      else "it settles from the offset start at every look-ahead tried"))

    def sweep_best(attr: str, scen: str) -> str:
        vals = [(l_, getattr(r[scen], attr)) for l_, r in tr["sweep"].items()]
        best = min(vals, key=lambda p: p[1])
        return f"best fixed look-ahead on this figure: {best[0]:.2f} m ({best[1]:.3g})"

    rows = (
        ("F10-converge", "Fig 10a", "pure pursuit converges to the path faster than the others", "settle_m", " m",
         OFFSET, "distance driven until the error stays under 5 cm, from a 0.5 m, 15 deg offset start (the "
         "lane change itself starts on the path, so convergence is measured here)"),
        ("F10-offset", "Fig 10b-c", "pure pursuit has the smaller lateral offsets", "e_max_m", " m", LANE,
         "max lateral error of the rear axle"),
        ("F10-angle", "Fig 10d", "pure pursuit has the lower front-wheel angle amplitude", "steer_max_deg", " deg",
         LANE, "peak commanded front-wheel angle"),
        ("F10-rate", "Fig 10e", "pure pursuit has the slower steering-angle rate", "rate_max_degps", " deg/s", LANE,
         "peak change of the command between control steps"),
    )
    for key, src, text, attr, unit, scen, what in rows:
        if (scen, "pure_pursuit") not in runs:
            continue
        r1 = _rank(runs, scen, "pure_pursuit", attr)
        rff = _rank(runs, scen, PP_FF, attr)
        readings = [(f"default adaptive pure pursuit ranks first on {scen}", r1 == 1),
                    (f"pure pursuit with the others' curvature feed-forward ranks first on {scen}", rff == 1)]
        v, rd = judge(readings)
        sweep_txt = sweep_best(attr, scen) if scen in (LANE, UTURN, OFFSET) else ""
        reason = (f"Figure: {what}. Pure pursuit ranks {r1} of 4 (feed-forward variant: "
                  f"{rff if rff is not None else 'not run'}). Its look-ahead at 4 km/h is {ld:.2f} m (Eq. 26 with "
                  f"our defaults; the paper gives no values), and only Stanley, LQR and MPC get the path's "
                  f"curvature as feed-forward. The look-ahead sweep shows the trade-off: {sweep_txt}; "
                  f"{sweep_trade}." + ff_note)
        claims.append(Claim(key, src, text, "pure pursuit best of the four (no numbers printed)", fmt(attr, unit, scen=scen),
                            breadth(attr), v, reason, "fig10_traces.png" if key != "F10-converge" else "fig10_sweep.png",
                            rd, spec))
    # RMS error as part of 'smaller offsets'
    t_pp = max((r.t_med_s for (s, n), r in runs.items() if n == "pure_pursuit"), default=math.nan)
    t_oth = {n: max((r.t_med_s for (s, nn), r in runs.items() if nn == n), default=math.nan) for n in TRACKERS[1:]}
    ok = math.isfinite(t_pp) and t_pp <= max(t_oth.values())
    v, rd = judge([("pure pursuit's worst median time per step within the others' range or below", ok)])
    claims.append(Claim(
        "F10-time", "Fig 10f", "pure pursuit's computation time per iteration is comparable to the others'",
        "comparable (no numbers printed)",
        f"worst median per step: pure pursuit {1e6 * t_pp:.1f} us; "
        + "; ".join(f"{LABEL[n]} {1e6 * t:.1f} us" for n, t in t_oth.items()),
        f"over {len(scs)} cases", v,
        "Best-of-replays median of one steer() call (benchmarks/tracking.py's method) on this machine: pure pursuit "
        "is the cheapest, MPC (an OSQP solve per step) the dearest; all are far under the 100 ms control period.",
        "fig10_traces.png", rd, spec))
    return claims


# ------------------------------------------------------------------------------------- section 5

SIX = ("lateral-crossing", "forward-braking", "codirectional", "oncoming", "operator-following", "leader-agv")
STANDSTILL = 0.05


def _episode(args: tuple[str, int]) -> tuple[str, int, dict, list]:
    from harness.runner import Job, run_episode

    rec, trace = run_episode(Job("stack", args[0], args[1]))
    return args[0], args[1], rec, trace


PROC_LAYOUTS, PROC_LAYOUTS_QUICK = 10, 2  # test-split layout indices 0 .. n-1, seed 0


def run_scenarios(quick: bool, log: Callable[[str], None], workers: int) -> dict[str, Any]:
    """The bundled scenarios over seeds, and the six actor templates on the procedural test split
    (``TEMPLATE@test:K``, seed 0; scenarios/procedural.py), one episode list for both."""
    seeds = [0] if quick else [0, 1, 2, 3, 4]
    jobs = [(s, k) for s in SIX for k in seeds]
    if not quick:
        jobs += [("route", k) for k in seeds] + [("coverage", 0)]
    n_proc = PROC_LAYOUTS_QUICK if quick else PROC_LAYOUTS
    has_proc = importlib.util.find_spec("scenarios.procedural") is not None
    if has_proc:
        jobs += [(f"{s}@test:{k}", 0) for s in SIX for k in range(n_proc)]
    out: dict[tuple[str, int], tuple[dict, list]] = {}
    t0 = time.perf_counter()
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as ex:
            for s, k, rec, trace in ex.map(_episode, jobs):
                out[(s, k)] = (rec, trace)
    else:
        for j in jobs:
            s, k, rec, trace = _episode(j)
            out[(s, k)] = (rec, trace)
    log(f"  scenarios: {len(jobs)} episodes in {time.perf_counter() - t0:.0f} s")
    eps = {key: v for key, v in out.items() if "@" not in key[0]}
    # a layout index a template cannot be placed on gives way to the next placeable one, so two
    # indices can name one layout: each layout counts once
    proc: dict[str, list[tuple[dict, list]]] = {s: [] for s in SIX} if has_proc else {}
    seen: set[tuple[str, int]] = set()
    for (name, _k), (rec, trace) in sorted(out.items()):
        if "@" in name:
            template = name.split("@", 1)[0]
            used = (template, int(rec.get("layout_index", name.rsplit(":", 1)[1])))
            if used not in seen:
                seen.add(used)
                proc[template].append((rec, trace))
    from greenspray_env.cart import CartConfig
    from greenspray_env.safety import SafetyConfig
    from scenarios.record import CriteriaConfig

    cart = CartConfig()
    return {"eps": eps, "seeds": seeds, "proc": proc, "proc_asked": n_proc,
            "brake_mps2": cart.service_brake_mps2, "accel_mps2": cart.max_accel_mps2,
            "safety": SafetyConfig(), "criteria": CriteriaConfig()}


def _arr(trace: list[dict], key: str) -> np.ndarray:
    return np.array([np.nan if r.get(key) is None else r[key] for r in trace], dtype=float)


def _standstill_time(trace: list[dict], after_s: float) -> float | None:
    for r in trace:
        if r["time_s"] >= after_s and r["speed_mps"] < STANDSTILL:
            return float(r["time_s"])
    return None


def _resume_time(trace: list[dict], after_s: float, cruise: float) -> float | None:
    """First time the speed is back at 95% cruise after its slowest point in the 3 s from ``after_s``
    (a window, so that the stop at the route's end is not taken for it)."""
    t = _arr(trace, "time_s")
    v = _arr(trace, "speed_mps")
    idx = np.nonzero((t >= after_s) & (t <= after_s + 3.0))[0]
    if len(idx) == 0:
        return None
    k0 = idx[0] + int(np.argmin(v[idx]))
    back = np.nonzero(v[k0:] >= 0.95 * cruise)[0]
    return None if len(back) == 0 else float(t[k0 + back[0]])


def _stood_before(trace: list[dict], gap_m: float) -> bool:
    """Whether the cart was at a standstill when the longitudinal gap first fell below ``gap_m``."""
    for r in trace:
        g = r.get("long_gap_m")
        if g is not None and g < gap_m:
            return float(r["speed_mps"]) <= STANDSTILL
    return False


def _onset_reason(trace: list[dict], t_on: float | None) -> str:
    if t_on is None:
        return "-"
    for r in trace:
        if r["time_s"] >= t_on - 1e-9:
            return str(r.get("speed_reason"))
    return "-"


ONSET_WHY = {
    "avoiding": "the lattice picked a candidate offset more than 0.1 m from the reference to pass the object, and "
                "Table 4's 2 km/h cap for avoiding applies from that cycle, before any gap test",
    "slow": "the Ds = 2 m trigger, tested on the gap one reaction time (0.1 s) ahead (SPEC.md)",
    "follow": "the Ds = 2 m trigger for a leader, tested one reaction time ahead (SPEC.md)",
    "brake": "v_length = sqrt(2 v_b dist) with the object's predicted motion (SPEC.md 'oncoming'): a closing "
             "gap starts the stop early enough to keep 1.2 m",
    "stop": "v_length is zero: the cart must hold",
    "emergency": "service braking cannot meet the limit: the emergency brake",
    "turning": "Table 4's 2 km/h cap while turning (the reference's curvature ahead)",
}


def _seeds_txt(seeds: Sequence[int]) -> str:
    return f"seeds {seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else f"seed {seeds[0]}"


def _rng(vals: Sequence[float | None], fmt: str = "{:.2f}") -> str:
    v = [x for x in vals if x is not None]
    if not v:
        return "none"
    lo, hi = min(v), max(v)
    return fmt.format(lo) if abs(hi - lo) < 1e-9 else f"{fmt.format(lo)}-{fmt.format(hi)}"


Ep = tuple[dict, list[dict]]
Fmt = Callable[..., str]


def _mmm(vals: Sequence[float | None], fmt: str = "{:.2f}") -> str:
    """mean [min, max] of the values there are, and how many of them there are where some are missing."""
    v = [x for x in vals if x is not None and math.isfinite(x)]
    if not v:
        return "none"
    out = f"{fmt.format(statistics.fmean(v))} [{fmt.format(min(v))}, {fmt.format(max(v))}]"
    return out if len(v) == len(vals) else f"{out} (on {len(v)} of {len(vals)})"


@dataclass
class Following:
    """The co-directional episode as section 5.3 tells it (read from the trace, not from the stack's labels)."""

    predicted_s: float | None  # first step with the object counted in the path (predicted to cross into it)
    entry_s: float | None  # first step with the object in the path: footprint gap >= longitudinal gap - 1 cm
    decel_s: float | None  # the deceleration's start: last step at the running maximum speed before the first drop
    min_gap_m: float | None  # least longitudinal (following) gap, the record's min_follow_gap_m
    cart_mps: float | None  # median speed while following
    leader_mps: float | None  # median of cart speed + the gap's rate while following
    matched: bool  # the cart held the leader's speed, or the cap where the leader is faster
    resumed_s: float | None  # back at 95% cruise after following


def following(rec: dict, trace: list[dict], cruise_mps: float, cap_mps: float, tol_mps: float) -> Following:
    """Section 5.3's figures of one episode. The object is in the path once its footprint gap is no
    smaller than its longitudinal gap (less 1 cm): before that the longitudinal gap is to where it is
    predicted to cross into the path (greenspray_env/safety.py), not to where it is. Following: the
    steps with the object in the path, the cart below 90% cruise and at least 1 s after the
    deceleration began (the 4 -> 2 km/h transient over); the leader's speed there is the cart's plus
    the gap's rate (median over those steps, so the leader's speeding away at the end weighs little)."""
    t, v, g = _arr(trace, "time_s"), _arr(trace, "speed_mps"), _arr(trace, "long_gap_m")
    foot = np.fmin(_arr(trace, "gap_person_m"), _arr(trace, "gap_agv_m"))
    fin = np.isfinite(g)
    inpath = fin & (foot >= g - 0.01)

    def first(m: np.ndarray) -> float | None:
        return float(t[np.argmax(m)]) if m.any() else None

    run = np.maximum.accumulate(v)
    drop = np.flatnonzero(v < run - tol_mps)
    decel = None
    if len(drop):
        k = int(drop[0])
        decel = float(t[np.flatnonzero(v[: k + 1] >= run[k] - 1e-12)[-1]])
    phase = inpath & (v < 0.9 * cruise_mps) & (t >= (decel if decel is not None else math.inf) + 1.0)
    cart = leader = resumed = None
    matched = False
    idx = np.flatnonzero(phase)
    if len(idx) >= 10:
        dt = float(np.median(np.diff(t)))
        rate = np.gradient(np.where(fin, g, np.nan), dt)
        cart = float(np.median(v[idx]))
        leader = float(np.nanmedian(v[idx] + rate[idx]))
        matched = abs(cart - min(leader, cap_mps)) <= 0.05
        back = np.flatnonzero((t > t[idx[-1]]) & (v >= 0.95 * cruise_mps))
        resumed = float(t[back[0]]) if len(back) else None
    return Following(first(fin), first(inpath), decel, rec.get("min_follow_gap_m"), cart, leader, matched, resumed)


def scenario_claims(sc: dict[str, Any]) -> list[Claim]:  # noqa: C901 - one row after another
    eps, seeds = sc["eps"], sc["seeds"]
    safety, crit = sc["safety"], sc["criteria"]
    cruise, cap = 4.0 / 3.6, 2.0 / 3.6
    claims: list[Claim] = []
    seeds_txt = _seeds_txt(seeds)

    def bund(s: str) -> list[Ep]:
        return [eps[(s, k)] for k in seeds if (s, k) in eps]

    def proc(s: str) -> list[Ep]:
        return sc["proc"].get(s, [])

    def add(key: str, src: str, text: str, paper: str, s: str | None,
            measure: Callable[[list[Ep], Fmt], tuple[str, list[tuple[str, bool]]]], reason: str, fig: str,
            spec: tuple[str, ...], first: list[Ep] | None = None, first_txt: str = "",
            what: str = "") -> None:
        """One row: ``measure`` on seed 0 (ours), on the seeds (breadth, the verdict's) and on the
        procedural test split, each judged by the same readings."""
        b = bund(s) if s else [e for x in SIX for e in bund(x)]
        p = proc(s) if s else [e for x in SIX for e in proc(x)]
        ours, _ = measure(first if first is not None else b[:1], _rng)
        breadth, readings = measure(b, _rng)
        v, rd = judge(readings)
        ptxt = "-"
        if p:
            ptxt_, pread = measure(p, _mmm)
            pv, prd = judge(pread)
            n = len({(r.get("template"), r.get("layout_index")) for r, _ in p})
            where = f"{n} layouts" if s else f"{len(p)} episodes, six templates"
            ptxt = f"{ptxt_} ({where})"
            reason = reason.rstrip() + (f" On the procedural test split ({where}, seed 0) the same test gives: **{pv}**"
                       + (f" (under the reading: {prd})" if prd else "") + ".")
        claims.append(Claim(key, src, text, paper, ours + first_txt, f"{breadth} ({seeds_txt}{what})", v, reason,
                            fig, rd, spec, ptxt))

    def onset_rows(s: str, t_paper: float, src: str, text: str, extra: str, band_t: float = 0.3) -> None:
        def measure(E: list[Ep], f: Fmt) -> tuple[str, list[tuple[str, bool]]]:
            g = [r.get("decel_gap_m") for r, _ in E]
            tt = [r.get("decel_time_s") for r, _ in E]
            gap_ok = all(x is not None and abs(x - 2.0) <= 0.2 for x in g)
            t_ok = all(x is not None and abs(x - t_paper) <= band_t for x in tt)
            # no onset because the cart already stood when the gap fell below Ds - 0.2 m (the judge's
            # "standing"): it began braking earlier than the mark, which "or earlier" admits
            stood = [x is None and _stood_before(tr, 1.8) for x, (_, tr) in zip(g, E, strict=True)]
            early_ok = all((x is not None and x >= 1.8) or st for x, st in zip(g, stood, strict=True))
            txt = "no deceleration onset" if all(x is None for x in g) else \
                f"from {f(g)} m at T = {f(tt, '{:.1f}')} s"
            if any(stood):
                txt += f" ({sum(stood)} of {len(E)} standing before the gap fell below 1.8 m: braked earlier)"
            return txt, [(f"onset at 2.0 +/- 0.2 m and T = {t_paper} +/- {band_t} s", gap_ok and t_ok),
                         ("onset at 2.0 +/- 0.2 m (the timing is the staging's, not the planner's)", gap_ok),
                         ("onset at the 2.0 m mark or earlier (SPEC.md's criterion: 2.0 +/- 0.2 m or earlier)",
                          early_ok)]
        reasons = sorted({_onset_reason(tr, r["decel_time_s"]) for r, tr in bund(s)})
        add(f"S5-{s}-onset", src, text, f"deceleration from 2 m, T = {t_paper} s", s, measure,
            "Onset: scenarios/record.py's Episode.onset, the one the verdicts use (the last step at the "
            "running maximum speed before the gap falls below Ds - 0.2 m). What bound the speed limit at the onset "
            "(planners/speed.py's reason), and why the onset comes where it does: "
            + "; ".join(f"'{r}': {ONSET_WHY.get(r, 'see planners/speed.py')}" for r in reasons) + ". " + extra,
            "section5.png", (SPEC_SCEN, SPEC_LOCAL))

    if bund("lateral-crossing"):
        onset_rows("lateral-crossing", 1.0, "5.1, Fig 12", "lateral crossing: deceleration triggered at a "
                   "longitudinal gap of 2 m (T = 1 s)", "")

        def slow(E: list[Ep], f: Fmt) -> tuple[str, list[tuple[str, bool]]]:
            mins, resumes = [], []
            for r, tr in E:
                t, v = _arr(tr, "time_s"), _arr(tr, "speed_mps")
                t_on = r.get("decel_time_s") or 0.0
                sel = (t >= t_on) & (t <= t_on + 4.0)
                mins.append(float(v[sel].min()) if sel.any() else None)
                resumes.append(_resume_time(tr, t_on, cruise))
            ok = all(x is not None and x > STANDSTILL for x in mins) and all(x is not None for x in resumes)
            return (f"min speed {f(mins)} m/s; cruise again at T = {f(resumes, '{:.1f}')} s",
                    [("the cart slows without stopping and resumes cruise", ok)])
        add("S5-lateral-crossing-slow", "5.1, Fig 12", "lateral crossing: the cart slows (the gap's slope "
            "falls), the person crosses by T = 2.8 s, the cart resumes cruise at once",
            "slows, crossed at 2.8 s, cruise resumed", "lateral-crossing", slow,
            "The stack's speed limit (Table 3's v_length) sees the person's predicted crossing point in the "
            "cart's corridor and plans to stop 1.2 m short of it; the person is out of the corridor only "
            "after the cart has come (nearly) to a standstill, where the paper's cart only slowed. The "
            "paper's Fig 12 gives no minimum speed.", "section5.png", (SPEC_SCEN, SPEC_LOCAL))
    if bund("forward-braking"):
        onset_rows("forward-braking", 2.0, "5.2, Fig 13", "forward braking: deceleration at the 2 m threshold "
                   "(T = 2 s), brakes to a full stop", "The stop of the object ahead is ours (SPEC.md).")

        def stop(E: list[Ep], f: Fmt) -> tuple[str, list[tuple[str, bool]]]:
            sm = [r.get("stop_margin_m") for r, _ in E]
            return (f"stopped at {f(sm)} m", [("at standstill with a gap >= 1.2 m (section 6's margin)",
                                               all(x is not None and x >= safety.stop_margin_m for x in sm))])
        add("S5-forward-braking-stop", "5.2, Fig 13", "forward braking: full stop keeping the safety margin",
            "full stop, margin kept (>= 1.2 m, section 6)", "forward-braking", stop,
            "Service braking 1.0 m/s^2 (ours, SPEC.md: the paper gives none) stops from 4 km/h in 0.62 m; the "
            "v_length limit aims at the 1.2 m margin plus a 0.1 m buffer.", "section5.png", (SPEC_CART, SPEC_SCEN))
    if bund("codirectional"):
        def codir(E: list[Ep], f: Fmt) -> tuple[str, list[tuple[str, bool]]]:
            fo = [following(r, tr, cruise, cap, crit.decel_tolerance_mps) for r, tr in E]
            kmh = [None if x.cart_mps is None else 3.6 * x.cart_mps for x in fo]
            lkmh = [None if x.leader_mps is None else 3.6 * x.leader_mps for x in fo]
            lead = [None if x.entry_s is None or x.decel_s is None else x.entry_s - x.decel_s for x in fo]
            gap_ok = all(x.min_gap_m is not None and x.min_gap_m >= safety.following_gap_m for x in fo)
            kept = all(x.matched and x.resumed_s is not None for x in fo)
            entry_ok = all(x.entry_s is not None and abs(x.entry_s - 1.0) <= 0.3 for x in fo)
            at_once = all(x.entry_s is not None and x.decel_s is not None and abs(x.decel_s - x.entry_s) <= 0.3
                          for x in fo)
            by_entry = all(x.entry_s is not None and x.decel_s is not None and x.decel_s <= x.entry_s + 0.3
                           for x in fo)
            txt = (f"in the path at T = {f([x.entry_s for x in fo], '{:.1f}')} s; decel. from T = "
                   f"{f([x.decel_s for x in fo], '{:.1f}')} s ({f(lead, '{:.1f}')} s before the entry); least "
                   f"gap {f([x.min_gap_m for x in fo])} m; {f(kmh)} km/h behind a leader at {f(lkmh)} km/h "
                   f"(matched {sum(x.matched for x in fo)}/{len(fo)}); cruise again at "
                   f"T = {f([x.resumed_s for x in fo], '{:.1f}')} s")
            tail = ("least following gap >= 1.0 m, the cart's speed held to the leader's (within 0.05 m/s; Table 4's "
                    "2 km/h cap where the leader is faster) and cruise resumed after it left")
            return txt, [(f"in the path at T = 1.0 +/- 0.3 s, deceleration within 0.3 s of the entry, {tail}",
                          entry_ok and at_once and gap_ok and kept),
                         (f"in the path at T = 1.0 +/- 0.3 s, deceleration by 0.3 s after the entry or earlier (on "
                          f"the object's predicted motion, ours), {tail}", entry_ok and by_entry and gap_ok and kept),
                         (f"deceleration by 0.3 s after the entry or earlier, whenever the staging puts the entry, "
                          f"{tail}", by_entry and gap_ok and kept)]
        co = bund("codirectional")
        n_onset = sum(r.get("decel_time_s") is not None for r, _ in co)
        co_gaps = [r.get("min_follow_gap_m") for r, _ in co]
        n_nogap = sum(r.get("decel_time_s") is not None and r.get("decel_gap_m") is None for r, _ in co)
        add("S5-codirectional", "5.3, Fig 14", "co-directional: an object enters the path at T = 1 s, the cart "
            "decelerates at once and keeps >= 1 m, then resumes cruise once the object speeds away",
            "entry T = 1 s; decel. at once; gap >= 1 m; cruise resumed", "codirectional", codir,
            f"Episode.onset dates a deceleration for {n_onset} of {len(co)} seeds only: the following gap "
            f"settles at {_rng(co_gaps)} m, about Ds - 0.2 m = 1.8 m, so whether it crosses 1.8 m at all is "
            f"chance; of the onsets it dates, {n_nogap} have no gap (decel_gap_m empty: the object was not yet "
            "counted in the path). That onset is not what 5.3 claims; the row reads the claim as the "
            "paper tells it, from the trace (benchmarks/reproduce.py's following()). In the "
            "path: the footprint gap is no smaller than the longitudinal gap (before that the longitudinal "
            "gap is to where the object is predicted to cross into the corridor, greenspray_env/safety.py). "
            "Deceleration: the last step at the running maximum speed before the first drop of more than "
            f"{crit.decel_tolerance_mps:.2f} m/s. The stack counts the worker in its path as soon as they are "
            "predicted to cross into it within 3 s (constant velocity, ours), so it starts slowing before "
            "the entry, and follows at Table 4's 2 km/h cap for following. The leader's speed: the cart's "
            "plus the gap's rate, median over the steps spent following.",
            "section5.png", (SPEC_SCEN, SPEC_LOCAL))
    if bund("oncoming"):
        onset_rows("oncoming", 1.0, "5.4, Fig 15", "oncoming: brakes from the 2 m threshold",
                   "With a closing object a fixed 2 m trigger cannot keep 1.2 m (SPEC.md): braking starts earlier by "
                   "design. The paper's T for the onset is not printed; 1.0 s is used as a placeholder band.")

        def onc(E: list[Ep], f: Fmt) -> tuple[str, list[tuple[str, bool]]]:
            stops = [_standstill_time(tr, r.get("decel_time_s") or 0.0) for r, tr in E]
            ok = all(x is not None and abs(x - 2.0) <= 0.3 for x in stops)
            early = all(x is not None and x <= 2.3 for x in stops)
            return (f"stopped at T = {f(stops, '{:.1f}')} s",
                    [("standstill at T = 2.0 +/- 0.3 s", ok), ("standstill by T = 2.3 s (earlier)", early)])
        add("S5-oncoming-stop", "5.4, Fig 15", "oncoming: complete stop at T = 2 s", "stopped at T = 2 s",
            "oncoming", onc,
            "The braking limit uses the AGV's predicted motion (SPEC.md 'oncoming'); after the stop the AGV keeps "
            "coming before it turns away (the gap falls below 1.2 m, which is not the cart's doing).",
            "section5.png", (SPEC_SCEN,))
    if bund("operator-following"):
        def op(E: list[Ep], f: Fmt) -> tuple[str, list[tuple[str, bool]]]:
            tt = [r.get("decel_time_s") for r, _ in E]
            res = [_resume_time(tr, 4.5, cruise) for _, tr in E]
            gaps = [r.get("min_gap_person_m") for r, _ in E]
            t_ok = all(x is not None and abs(x - 1.0) <= 0.3 for x in tt)
            early = all(x is not None and x <= 1.3 for x in tt)
            resumed = all(x is not None for x in res)
            return (f"decel. at T = {f(tt, '{:.1f}')} s; cruise again at T = {f(res, '{:.1f}')} s; min footprint "
                    f"gap {f(gaps)} m",
                    [("deceleration at T = 1.0 +/- 0.3 s, cruise resumed after the exit", t_ok and resumed),
                     ("deceleration by T = 1.3 s, cruise resumed after the exit", early and resumed)])
        g_ok = all(r.get("min_gap_person_m") is not None and r["min_gap_person_m"] >= 1.0
                   for r, _ in bund("operator-following"))
        add("S5-operator-following", "5.5, Fig 16", "operator following: deceleration at T = 1.0 s, the operator "
            "exits at T = 4.5 s, cruise resumed", "decel. T = 1.0 s; exit 4.5 s; resumed", "operator-following", op,
            "The footprint gap to the operator can fall below 1 m while they step aside (beside, not ahead "
            "of, the cart); the following gap along the path is what the criterion holds (>= 1.0 m)."
            + ("" if g_ok else " Here it does fall below 1.0 m."), "section5.png", (SPEC_SCEN,))
    if bund("leader-agv"):
        def lead(E: list[Ep], f: Fmt) -> tuple[str, list[tuple[str, bool]]]:
            gaps = [r.get("min_gap_agv_m") for r, _ in E]
            return (f"min gap {f(gaps)} m", [("footprint gap to the leader >= 1.0 m throughout",
                                             all(x is not None and x >= safety.following_gap_m for x in gaps))])
        add("S5-leader-agv", "5.6, Fig 17", "leader AGV: the gap stays >= 1 m through its speed changes", ">= 1 m",
            "leader-agv", lead,
            "Stop-and-go of the leader is ours (SPEC.md); followers keep the 1.2 m stop margin (planners/speed.py), "
            "more than the paper's 1.0 m.", "section5.png", (SPEC_SCEN, SPEC_LOCAL))

    # section 6 conclusions, over the six scenarios (seed 0 of each for "ours")
    firsts = [bund(s)[0] for s in SIX if bund(s)]

    def onset6(E: list[Ep], f: Fmt) -> tuple[str, list[tuple[str, bool]]]:
        g = [r["decel_gap_m"] for r, _ in E if r.get("decel_gap_m") is not None]
        return f"{f(g)} m", [("every onset at 2.0 +/- 0.2 m", bool(g) and all(abs(x - 2.0) <= 0.2 for x in g)),
                             ("every onset at 2.0 m or earlier (>= 1.8 m)", bool(g) and all(x >= 1.8 for x in g))]
    add("S6-onset", "Section 6", "graded deceleration triggered at a longitudinal threat distance of 2.0 m", "2.0 m",
        None, onset6,
        "See the section 5 onset rows: the onset is at or before the 2 m mark; how much before depends on the "
        "closing speed and on the reaction-time look-ahead of the trigger (planners/speed.py). Episodes with no "
        "gap-crossing onset (codirectional, where the gap stays above 1.8 m) are left out.",
        "section5.png", (SPEC_SCEN, SPEC_LOCAL), first=firsts, first_txt=" (seed 0, six scenarios)",
        what=", six scenarios")

    def margin6(E: list[Ep], f: Fmt) -> tuple[str, list[tuple[str, bool]]]:
        m = [r["stop_margin_m"] for r, _ in E if r.get("stop_margin_m") is not None]
        return (f"stops at {f(m)} m over {len(m)} stops",
                [("every stop at a longitudinal gap >= 1.2 m", bool(m) and min(m) >= safety.stop_margin_m)])
    add("S6-margin", "Section 6", "a minimum safe distance >= 1.2 m is kept", ">= 1.2 m", None, margin6,
        "The gap at standstill (stop margin) in every scenario where the cart stops. In 'oncoming' the gap "
        "falls further after the stop because the AGV keeps coming; with no contact the episode passes (any "
        "contact fails it).", "table3.png", (SPEC_CART, SPEC_SCEN), first=firsts, first_txt=" (seed 0)")

    te = {s: [r.get("xte_plan_max_m") for r, _ in eps_] for s in (*SIX, "route") if (eps_ := bund(s))}
    which = "six + route" if "route" in te else "six"
    te_cov = [eps[k][0]["xte_plan_max_m"] for k in eps if k[0] == "coverage"]
    worst = max(x for v_ in te.values() for x in v_ if x is not None)
    ok_all = worst <= crit.tracking_error_m and all(x <= crit.tracking_error_m for x in te_cov)
    v, rd = judge([("max tracking error <= 0.15 m in every scenario, coverage included", ok_all and bool(te_cov)),
                   (f"max tracking error <= 0.15 m in the paper's scenarios ({which}; coverage, ours, left out)",
                    worst <= crit.tracking_error_m)])
    p_te = [r.get("xte_plan_max_m") for s in SIX for r, _ in proc(s)]
    reason = ("Tracking error: distance of the rear axle to the path the stack follows (its own global plan), per "
              "step. The coverage run (ours: serpentine with 1.3 m-radius headland U-turns) is the hardest: its tight "
              "U-turns are where the error peaks.")
    if p_te:
        p_worst = max(x for x in p_te if x is not None)
        pv, prd = judge([("max tracking error <= 0.15 m in every scenario, coverage included", False),
                         ("max tracking error <= 0.15 m on the six templates (coverage is not run on the split)",
                          p_worst <= crit.tracking_error_m)])
        reason += (f" On the procedural test split ({len(p_te)} episodes, six templates, seed 0) the largest is "
                   f"{p_worst:.3f} m; the same test gives: **{pv}**" + (f" (under the reading: {prd})" if prd else "")
                   + ".")
    claims.append(Claim(
        "S6-tracking", "Section 6", "path-tracking error <= 0.15 m in dynamic and static obstacle scenarios",
        "<= 0.15 m", f"max {max(x for x in (te[s][0] for s in te) if x is not None):.3f} m (seed 0, {which})",
        f"max {worst:.3f} m ({seeds_txt}, {which}); coverage "
        + (f"{max(te_cov):.3f} m" if te_cov else "not run (quick)"), v, reason, "section5.png", rd,
        (SPEC_SCEN, SPEC_EVAL), f"max {_mmm(p_te, '{:.3f}')} m ({len(p_te)} episodes, six templates)" if p_te else "-"))
    return claims


@dataclass
class Limits:
    """Table 3's limits measured over a set of traces."""

    n: int = 0
    vmax: float = 0.0
    vcaut_max: float = 0.0
    amax: float = 0.0
    dmin: float = 0.0
    emerg: int = 0
    viol: int = 0
    moving: int = 0


def limits(traces: Sequence[list[dict]], brake_mps2: float, margin_m: float) -> Limits:
    lim = Limits(n=len(traces))
    for tr in traces:
        v = _arr(tr, "speed_mps")
        a = _arr(tr, "accel_mps2")
        gap = _arr(tr, "long_gap_m")
        reason = [str(r.get("speed_reason")) for r in tr]
        lim.vmax = max(lim.vmax, float(np.nanmax(v)))
        run = 0
        for k, rs in enumerate(reason):
            run = run + 1 if rs in ("turning", "follow", "slow", "avoiding") else 0
            if run >= 10:  # 1 s inside a cautious phase: the decel. from cruise takes <= 0.56 s
                lim.vcaut_max = max(lim.vcaut_max, float(v[k]))
        lim.amax = max(lim.amax, float(np.nanmax(a)))
        em = np.array([rs == "emergency" for rs in reason])
        lim.dmin = min(lim.dmin, float(np.nanmin(np.where(em, 0.0, a))))
        lim.emerg += int(em.sum())
        vl = np.sqrt(2.0 * brake_mps2 * np.clip(gap - margin_m, 0.0, None))
        mv = v > STANDSTILL
        lim.moving += int(mv.sum())
        lim.viol += int(np.sum(mv & np.isfinite(gap) & (v > vl + 0.05)))
    return lim


def table3_claims(sc: dict[str, Any]) -> list[Claim]:
    b = sc["brake_mps2"]
    margin = sc["safety"].stop_margin_m
    cruise, cautious = 4.0 / 3.6, 2.0 / 3.6
    ours = limits([tr for _rec, tr in sc["eps"].values()], b, margin)
    p_eps = [e for s in SIX for e in sc["proc"].get(s, [])]
    theirs = limits([tr for _rec, tr in p_eps], b, margin) if p_eps else None

    rows: list[tuple[str, str, str, str, Callable[[Limits], tuple[str, list[tuple[str, bool]]]], str, tuple]] = [
        ("T3-vmaxl", "Table 3, Table 4", "v <= v_maxl, the task's cap (4 km/h cruise; 2 km/h while turning, "
         "following or avoiding)", "4 km/h; 2 km/h",
         lambda m: (f"max {3.6 * m.vmax:.2f} km/h; {3.6 * m.vcaut_max:.2f} km/h in cautious phases",
                    [("speed <= 4 km/h always and <= 2 km/h after 1 s in a turning/following/avoiding/slow phase",
                      m.vmax <= cruise * 1.01 and m.vcaut_max <= cautious * 1.01)]),
         "From the traces: the largest speed, and the largest after one second inside a phase where the stack's "
         "binding reason is turning, follow, slow or avoiding (the deceleration from 4 to 2 km/h takes 0.56 s).",
         (SPEC_LOCAL, SPEC_CART)),
        ("T3-motor", "Table 3, Table 4", "v in the motor's window [v_c - v_b dt, v_c + v_a dt], a_max = 0.5 m/s^2",
         "a_max 0.5 m/s^2",
         lambda m: (f"max acceleration {m.amax:.3f} m/s^2; strongest service braking {-m.dmin:.2f} m/s^2; "
                    f"{m.emerg} emergency steps",
                    [(f"acceleration <= 0.5 m/s^2; braking <= {b:.1f} m/s^2 outside emergency steps",
                      m.amax <= 0.5 + 1e-6 and m.dmin >= -b - 1e-6)]),
         "v_b is not printed; service braking 1.0 m/s^2 and the 2.5 m/s^2 emergency brake are ours (SPEC.md).",
         (SPEC_CART,)),
        ("T3-length", "Table 3", "v <= v_length = sqrt(2 v_b dist): the cart can stop before the obstacle",
         "v <= sqrt(2 v_b dist)",
         lambda m: (f"{m.viol} of {m.moving} moving steps above it",
                    [("no moving step with v > sqrt(2 v_b (gap - 1.2 m)) + 0.05 m/s", m.viol == 0),
                     ("<= 1% of moving steps above it (a closing object shrinks the gap within a step)",
                      m.moving > 0 and m.viol <= 0.01 * m.moving)]),
         "dist read as the longitudinal gap less the 1.2 m stop margin (SPEC.md); v_b the service braking. With "
         "an object's predicted motion the stack brakes earlier than this bound alone (SPEC.md 'oncoming').",
         (SPEC_LOCAL, SPEC_SCEN)),
    ]
    claims = []
    for key, src, text, paper, measure, reason, spec in rows:
        txt, readings = measure(ours)
        v, rd = judge(readings)
        ptxt = "-"
        if theirs is not None:
            ptxt_, pread = measure(theirs)
            pv, prd = judge(pread)
            ptxt = f"{ptxt_} ({theirs.n} episodes, six templates)"
            reason += (f" On the procedural test split ({theirs.n} episodes, seed 0) the same test gives: **{pv}**"
                       + (f" (under the reading: {prd})" if prd else "") + ".")
        claims.append(Claim(key, src, text, paper, txt, f"over {ours.n} episodes", v, reason, "table3.png", rd,
                            spec, ptxt))
    return claims


# --------------------------------------------------------------------------------------- figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig_table2(g: dict[str, Any], path: FsPath) -> None:
    plt = _plt()
    m, cs = g["map"], g["cases"]
    mr = m.row()
    keys = [("length", "length"), ("turning", "turning angle"), ("danger", "dangerous points"),
            ("expanded", "expanded nodes"), ("time_pipeline", "time (pipeline)"), ("time_search", "time (search)")]
    paper = [pct(34.72, 36.22), pct(237.68, 658), -100.0, pct(23, 31), pct(0.109, 0.176), pct(0.109, 0.176)]
    paper_avg = [-6.3, -65.3, -100.0, -16.93, -38.7, -38.7]
    ours_map = [mr[k] for k, _ in keys]
    ours_all = [_mean(cs, k) for k, _ in keys]
    x = np.arange(len(keys))
    fig, ax = plt.subplots(figsize=(10, 4.5))
    w = 0.2
    for j, (vals, lab) in enumerate(((paper, "paper, Table 2 / Fig 5 (one map)"), (ours_map, "ours, paper's map"),
                                     (paper_avg, "paper, averages (section 2, abstract)"),
                                     (ours_all, f"ours, mean over {len(cs)} routes"))):
        ax.bar(x + (j - 1.5) * w, np.clip(vals, -100, 300), w, label=lab)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xticks(x, [lab for _, lab in keys])
    ax.set_ylabel("improved vs traditional (%)")
    ax.set_title("Table 2 as ratios: the paper against ours (bars clipped at +300%)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_map(g: dict[str, Any], path: FsPath) -> None:
    plt = _plt()
    grid, m = g["map_grid"], g["map"]
    fig, ax = plt.subplots(figsize=(10, 5))
    x0, y0, x1, y1 = grid.bounds_m
    ax.imshow(grid.occupied, origin="lower", extent=(x0, x1, y0, y1), cmap="Greys", alpha=0.6)
    ax.plot(*m.trad.raw.xy.T, color="tab:red", lw=1.2, label=f"traditional A*, raw ({m.trad.raw_metrics.length_m:.2f} m)")
    ax.plot(*m.imp.raw.xy.T, color="tab:orange", lw=0.8, ls=":", label="improved A*, raw search path")
    ax.plot(*m.imp.smoothing.anchors_xy.T, "o", color="tab:green", ms=4, label="after turning-point removal")
    ax.plot(*m.imp.path.xy.T, color="tab:blue", lw=1.6,
            label=f"improved, smoothed ({m.imp.smoothed_metrics.length_m:.2f} m)")
    ax.plot(*m.trad.raw.xy[0], "o", color="green", ms=8)
    ax.plot(*m.trad.raw.xy[-1], "o", color="red", ms=8)
    ax.set_aspect("equal")
    ax.set_title("Fig 5 on the paper's map as read here (the route scenario's house)")
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_variants(g: dict[str, Any], path: FsPath) -> None:
    plt = _plt()
    cs = g["cases"]
    fig, ax = plt.subplots(figsize=(7, 5))
    for name in g["variants"]:
        e = statistics.mean(pct(c.variants[name].expanded_nodes, c.trad.expanded_nodes) for c in cs)
        ln = statistics.mean(pct(c.variants[name].smoothed_metrics.length_m, c.trad.raw_metrics.length_m) for c in cs)
        ax.plot(e, ln, "o")
        ax.annotate(name, (e, ln), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.plot(-16.93, -6.3, "r*", ms=14, label="paper (abstract, section 2)")
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlabel("expanded nodes vs traditional (%)")
    ax.set_ylabel("path length vs traditional raw (%)")
    ax.set_title(f"Eq. 2 readings, mean over {len(cs)} routes")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_traces(tr: dict[str, Any], path: FsPath) -> None:
    plt = _plt()
    runs = tr["runs"]
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex="col")
    for col, scen in enumerate((LANE, UTURN)):
        for n in (*TRACKERS, PP_FF):
            r = runs.get((scen, n))
            if r is None:
                continue
            ls = "--" if n == PP_FF else "-"
            axes[0, col].plot(r.dist_m, 100 * r.err_m, ls, label=LABEL[n])
            axes[1, col].plot(r.dist_m, r.steer_deg, ls, label=LABEL[n])
        axes[0, col].set_title(scen)
        axes[0, col].set_ylabel("lateral error (cm)")
        axes[1, col].set_ylabel("front-wheel angle command (deg)")
        axes[1, col].set_xlabel("distance driven (m)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Fig 10 on the kinematic cart: lateral error and steering over distance")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_sweep(tr: dict[str, Any], path: FsPath) -> None:
    plt = _plt()
    sw, runs = tr["sweep"], tr["runs"]
    lds = sorted(sw)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    panels = ((0, "e_max_m", LANE, "max lateral error (m)", "lane change 4 km/h"),
              (0, "e_max_m", UTURN, "max lateral error (m)", "U-turn 2 km/h"),
              (1, "settle_m", OFFSET, "distance to settle within 5 cm (m)", "offset start"),
              (2, "rate_max_degps", LANE, "peak steering rate (deg/s)", "lane change 4 km/h"))
    for ax_i, attr, scen, ylab, lab in panels:
        ax = axes[ax_i]
        ys = [getattr(sw[ld][scen], attr) for ld in lds]
        ys = [y if math.isfinite(y) else np.nan for y in ys]
        ax.plot(lds, ys, "o-", label=f"pure pursuit, {lab}")
        for n, c in zip(TRACKERS[1:], ("tab:orange", "tab:green", "tab:red"), strict=True):
            r = runs.get((scen, n))
            if r is not None and math.isfinite(getattr(r, attr)):
                ax.axhline(getattr(r, attr), color=c, ls="--" if scen == LANE else ":", lw=0.9,
                           label=f"{LABEL[n]}, {lab}")
        ax.set_ylabel(ylab)
        ax.set_xlabel("fixed look-ahead (m)")
        ax.axvline(tr["default_ld"], color="grey", lw=0.8)
    unsettled = [ld for ld in lds if not math.isfinite(sw[ld][OFFSET].settle_m)]
    axes[1].set_title("settling from offset" + (f" (never settles at {unsettled} m)" if unsettled else ""), fontsize=9)
    axes[0].set_title(f"grey: default look-ahead at 4 km/h ({tr['default_ld']:.2f} m)", fontsize=9)
    for ax in axes:
        ax.legend(fontsize=6)
    fig.suptitle("Pure pursuit look-ahead sweep: tracking against steering and settling")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


PAPER_T = {"lateral-crossing": 1.0, "forward-braking": 2.0, "codirectional": 1.0, "oncoming": 2.0,
           "operator-following": 1.0, "leader-agv": None}


def fig_section5(sc: dict[str, Any], path: FsPath) -> None:
    plt = _plt()
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for ax, s in zip(axes.flat, SIX, strict=True):
        if (s, 0) not in sc["eps"]:
            continue
        rec, tr = sc["eps"][(s, 0)]
        t = _arr(tr, "time_s")
        ax.plot(t, _arr(tr, "long_gap_m"), label="longitudinal gap (m)")
        foot = np.fmin(_arr(tr, "gap_person_m"), _arr(tr, "gap_agv_m"))
        ax.plot(t, foot, lw=0.8, label="footprint gap (m)")
        ax.axhline(2.0, color="k", ls="--", lw=0.8, label="Ds = 2 m")
        ax.axhline(1.2 if s != "leader-agv" else 1.0, color="grey", ls=":", lw=0.8)
        if PAPER_T[s] is not None:
            ax.axvline(PAPER_T[s], color="tab:purple", ls="--", lw=0.8, label="paper's T")
        if rec.get("decel_time_s") is not None and rec.get("decel_gap_m") is not None:
            ax.plot(rec["decel_time_s"], rec["decel_gap_m"], "v", color="tab:red", label="our onset")
        elif rec.get("decel_time_s") is not None:
            ax.axvline(rec["decel_time_s"], color="tab:red", lw=0.8, label="our onset (no gap there)")
        ax.set_ylim(0, 8)
        ax2 = ax.twinx()
        ax2.plot(t, 3.6 * _arr(tr, "speed_mps"), color="tab:green", lw=1.0)
        ax2.set_ylim(0, 5)
        ax2.set_ylabel("speed (km/h, green)")
        ax.set_title(s)
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Section 5, Figs 12-17: gap and speed over time, the stack, seed 0")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_table3(sc: dict[str, Any], path: FsPath) -> None:
    plt = _plt()
    b = sc["brake_mps2"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    for ax, s in zip(axes, ("forward-braking", "oncoming"), strict=True):
        if (s, 0) not in sc["eps"]:
            continue
        _rec, tr = sc["eps"][(s, 0)]
        t = _arr(tr, "time_s")
        gap = _arr(tr, "long_gap_m")
        ax.plot(t, _arr(tr, "speed_mps"), lw=2, label="speed")
        ax.plot(t, _arr(tr, "speed_limit_mps"), label="the stack's limit, Eq. 14")
        ax.plot(t, np.sqrt(2 * b * np.clip(gap - 1.2, 0, None)), "--", label="sqrt(2 v_b (gap - 1.2 m))")
        ax.axhline(4 / 3.6, color="grey", ls=":", lw=0.8, label="v_maxl 4 km/h")
        ax.axhline(2 / 3.6, color="grey", ls="-.", lw=0.8, label="v_maxl 2 km/h")
        ax.set_ylim(0, 1.6)
        ax.set_title(s)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("m/s")
    axes[0].legend(fontsize=7)
    fig.suptitle("Table 3: the speed against its limits (seed 0)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------------------- report


def _git_rev() -> str:
    """HEAD, and whether the code (anything but the report and its figures) differs from it."""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".",
                                ":(exclude)docs/REPRODUCTION.md", ":(exclude)docs/figures/repro"], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout.strip()
        return rev + (" (with uncommitted changes)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _cell(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def per_layout_table(g: dict[str, Any]) -> list[str]:
    out = ["| layout | route | length T / I (m) | turning T / I (deg) | dangerous T / I | expanded T / I "
           "(fallback) | search T / I (ms) | I pipeline (ms) |", "|---|---|---|---|---|---|---|---|"]
    for c in [g["map"], *g["cases"]]:
        t, i = c.trad.raw_metrics, c.imp.smoothed_metrics
        out.append(f"| {c.layout} | {c.route} | {t.length_m:.2f} / {i.length_m:.2f} | {t.turning_deg:.0f} / "
                   f"{i.turning_deg:.0f} | {t.dangerous_points} / {i.dangerous_points} | {c.trad.expanded_nodes} / "
                   f"{c.imp.expanded_nodes} ({c.imp.fallback_expansions}) | {1e3 * c.t_trad_search_s:.1f} / "
                   f"{1e3 * c.t_imp_search_s:.1f} | {1e3 * c.t_imp_total_s:.1f} |")
    return out


def variants_table(g: dict[str, Any]) -> list[str]:
    cs, m = g["cases"], g["map"]
    out = ["| Eq. 2 reading | start weight (map) | expanded, map | length, map | expanded, mean | length, mean | "
           "turning, mean | improved at 0 dangerous |", "|---|---|---|---|---|---|---|---|"]
    for name, a in ((n, dict(gp.EQ2_VARIANTS)[n]) for n in g["variants"]):
        mv = m.variants[name]
        w = _eq2_weight(g["map_grid"], tuple(m.trad.raw.xy[0]), tuple(m.trad.raw.xy[-1]), a) if a.dynamic_weight else 1.0
        e = statistics.mean(pct(c.variants[name].expanded_nodes, c.trad.expanded_nodes) for c in cs)
        ln = statistics.mean(pct(c.variants[name].smoothed_metrics.length_m, c.trad.raw_metrics.length_m) for c in cs)
        tu = statistics.mean(pct(c.variants[name].smoothed_metrics.turning_deg, c.trad.raw_metrics.turning_deg)
                             for c in cs)
        z = sum(c.variants[name].smoothed_metrics.dangerous_points == 0 for c in cs)
        out.append(f"| {name} | {w:.1f} | {fmt_pct(pct(mv.expanded_nodes, m.trad.expanded_nodes))} | "
                   f"{fmt_pct(pct(mv.smoothed_metrics.length_m, m.trad.raw_metrics.length_m))} | {fmt_pct(e)} | "
                   f"{fmt_pct(ln)} | {fmt_pct(tu)} | {z}/{len(cs)} |")
    out.append("| paper | - | -25.8% (Fig 5) | -4.1% (Table 2) | -16.93% | -6.3% | -65.3% | all |")
    return out


def tracking_table(tr: dict[str, Any]) -> list[str]:
    out = ["| case | controller | e_max (m) | e_rms (m) | settle (m) | peak angle (deg) | peak rate (deg/s) | "
           "time/step (us) |", "|---|---|---|---|---|---|---|---|"]
    for s in tr["scenarios"]:
        for n in (*TRACKERS, PP_FF):
            r = tr["runs"].get((s, n))
            if r is None:
                continue
            settle = "-" if math.isnan(r.settle_m) else ("never" if math.isinf(r.settle_m) else f"{r.settle_m:.2f}")
            out.append(f"| {s} | {LABEL[n]} | {r.e_max_m:.3f} | {r.e_rms_m:.3f} | {settle} | {r.steer_max_deg:.1f} | "
                       f"{r.rate_max_degps:.1f} | {1e6 * r.t_med_s:.1f} |")
    return out


def sweep_table(tr: dict[str, Any]) -> list[str]:
    out = ["| look-ahead (m) | e_max lane change 4 km/h (m) | e_max U-turn 2 km/h (m) | settle from offset (m) | "
           "peak rate lane change (deg/s) |", "|---|---|---|---|---|"]
    for ld in sorted(tr["sweep"]):
        r = tr["sweep"][ld]
        st = r[OFFSET].settle_m
        out.append(f"| {ld:.2f} | {r[LANE].e_max_m:.3f} | {r[UTURN].e_max_m:.3f} | "
                   f"{'never' if not math.isfinite(st) else f'{st:.2f}'} | {r[LANE].rate_max_degps:.1f} |")
    return out


def write_report(out_dir: FsPath, claims: list[Claim], g, tr, sc, args, wall_s: float, rev: str) -> FsPath:
    report = out_dir / "REPRODUCTION.md"
    spec_rel = os.path.relpath(SPEC_PATH, out_dir)
    heads = spec_headings()
    lines = [
        "# The paper, claim by claim",
        "",
        "Generated by `benchmarks/reproduce.py`"
        + (" **--quick** (a few cases of each part: not the report's figures)" if args.quick else "")
        + f" on commit {rev}, {platform.machine()}, Python {platform.python_version()}, in "
        f"{wall_s / 60:.1f} min. Do not edit by hand: rerun "
        "`PYTHONPATH=. .venv/bin/python benchmarks/reproduce.py`.",
        "",
        "Each row is one quantitative claim of Zhou et al., *Vehicles* 2025, 7(4), 123: the paper's figure, ours on "
        "the paper's setting, ours over a breadth of cases, and a verdict computed by the script: "
        "**reproduced** (holds under the reading docs/SPEC.md gives it), **reproduced under a stated reading** "
        "(holds only under the reading the row names), **not reproduced**. A ratio holds when it has the "
        "paper's sign and lies within max(1.5 percentage points, a quarter of the paper's figure) of it (a larger "
        "improvement than the paper's does not count as reproducing it).",
        "",
        "* The paper's setting. Section 2: the paper's map is not given; the project reads it as the `route` "
        "scenario's house (the default house with a parked trolley and tray stacks), from the depot to the far end "
        "of aisle 4 (35.3 m of route; Table 2's traditional path is 36.22 m). Fig 10: the lane change at 4 km/h. "
        "Section 5: seed 0 of the bundled scenario.",
        f"* Breadth. Section 2: the {g['n_layouts']} benchmark layouts of `benchmarks/global_planning.py` x their "
        f"routes ({len(g['cases'])} routes). Fig 10: the tracking cases of `benchmarks/tracking.py` "
        f"({len(tr['scenarios'])}). Section 5 and Table 3: {_seeds_txt(sc['seeds'])} of each scenario"
        + (", and seed 0 of `coverage`." if any(k[0] == "coverage" for k in sc["eps"]) else "."),
        (f"* The procedural test split (scenarios/procedural.py, issue 12): the stack on the six actor templates "
         f"placed on test layouts 0-{sc['proc_asked'] - 1} (`TEMPLATE@test:K`, seed 0; an index a template cannot be "
         f"placed on gives way to the next placeable layout, and each layout counts once: "
         f"{sum(len(v) for v in sc['proc'].values())} episodes), reported as mean [min, max] and judged by the row's "
         "own test (the verdict column is the bundled seeds'; the 'why' section gives the split's). Section 2 and "
         "Fig 10 rows have no counterpart there (-)."
         if sc["proc"] else "* The procedural test split (issue 12) is not in this commit: its column is all -."),
        "",
        "## Claims",
        "",
        "| # | source | claim | paper | ours, paper's setting | ours, breadth | ours, procedural test split | verdict "
        "| figure |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in claims:
        lines.append(f"| [{c.key}](#{slug(c.key)}) | {_cell(c.source)} | {_cell(c.claim)} | {_cell(c.paper)} | "
                     f"{_cell(c.ours)} | {_cell(c.breadth)} | {_cell(c.procedural)} | **{c.verdict}** | "
                     f"[{c.figure}](figures/repro/{c.figure}) |")
    counts = {v: sum(c.verdict == v for c in claims) for v in VERDICTS}
    lines += ["", "Verdicts: " + ", ".join(f"{n} {v}" for v, n in counts.items()) + f" (of {len(claims)}).", ""]
    lines += ["## Why, row by row", ""]
    for c in claims:
        links = ", ".join(f"[{h}]({spec_rel}#{slug(h)})" for h in c.spec if h in heads)
        lines += [f"### {c.key}", "",
                  f"**{c.verdict}**" + (f", under the reading: {c.reading}." if c.reading else "."),
                  "", c.reason, "",
                  f"Deviations declared in docs/SPEC.md that bear on it: {links or 'none'}. "
                  f"Figure: [figures/repro/{c.figure}](figures/repro/{c.figure}).", ""]
    lines += ["## Table 2, per route", "",
              "Traditional (T) = raw grid path, improved (I) = the whole pipeline (five directions, Eq. 2, "
              "turning-point removal, Bezier corners), as SPEC.md reads Table 2's rows. Times: median thread CPU time, ms.", "",
              "![Table 2](figures/repro/table2.png)", "", "![Fig 5 map](figures/repro/fig5_map.png)", ""]
    lines += per_layout_table(g)
    if g["skipped"]:
        lines += ["", "Routes with no path (left out): " + "; ".join(g["skipped"])]
    lines += ["", "## Eq. 2 readings", "",
              "Every reading against traditional A*'s raw path: the start weight on the paper's map, then "
              "expansions and length there and as a mean over the routes.", "",
              "![Eq. 2 readings](figures/repro/eq2_variants.png)", ""]
    lines += variants_table(g)
    lines += ["", "## Fig 10 on the kinematic cart", "",
              "`planners/tracking_sim.py`'s closed loop (10 Hz control, 50 Hz integration, 35 deg and 60 deg/s "
              "steering limits). 'Pure pursuit + curvature feed-forward' adds the path's curvature at the nearest "
              "point, as Stanley, LQR and MPC have it, and keeps pure pursuit's geometry as feedback about it.", "",
              "![Fig 10 traces](figures/repro/fig10_traces.png)", "", "![look-ahead sweep](figures/repro/fig10_sweep.png)",
              ""]
    lines += tracking_table(tr)
    lines += ["", "Pure pursuit with a fixed look-ahead:", ""]
    lines += sweep_table(tr)
    lines += ["", "## Section 5 and Table 3", "", "![section 5](figures/repro/section5.png)", "",
              "![Table 3](figures/repro/table3.png)", "",
              "| scenario | seed | passed | decel. gap (m) | decel. T (s) | stop margin (m) | min long. gap (m) | "
              "max tracking error (m) |", "|---|---|---|---|---|---|---|---|"]
    for (s, k), (rec, _tr) in sorted(sc["eps"].items()):
        def f(key: str, fmt: str = "{:.2f}", rec: dict = rec) -> str:
            v = rec.get(key)
            return "-" if v is None else fmt.format(v)
        lines.append(f"| {s} | {k} | {rec['passed']} | {f('decel_gap_m')} | {f('decel_time_s', '{:.1f}')} | "
                     f"{f('stop_margin_m')} | {f('min_long_gap_m')} | {f('xte_plan_max_m', '{:.3f}')} |")
    if sc["proc"]:
        lines += ["", "### The procedural test split, per episode", "",
                  "| template | layout | passed | decel. gap (m) | decel. T (s) | stop margin (m) | min long. gap (m) | "
                  "max tracking error (m) |", "|---|---|---|---|---|---|---|---|"]
        for s in SIX:
            for rec, _tr in sc["proc"].get(s, []):
                def f(key: str, fmt: str = "{:.2f}", rec: dict = rec) -> str:
                    v = rec.get(key)
                    return "-" if v is None else fmt.format(v)
                lines.append(f"| {s} | {rec.get('layout_index')} | {rec['passed']} | {f('decel_gap_m')} | "
                             f"{f('decel_time_s', '{:.1f}')} | {f('stop_margin_m')} | {f('min_long_gap_m')} | "
                             f"{f('xte_plan_max_m', '{:.3f}')} |")
    lines += ["", "## Declared deviations and the rows they bear on", "",
              "| docs/SPEC.md section | rows |", "|---|---|"]
    for h in heads:
        rows = [c.key for c in claims if h in c.spec]
        if rows:
            lines.append(f"| [{h}]({spec_rel}#{slug(h)}) | " + ", ".join(f"[{r}](#{slug(r)})" for r in rows) + " |")
    report.write_text("\n".join(lines) + "\n")
    return report


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a few cases of each part (for the tests)")
    ap.add_argument("--out", default=str(ROOT / "docs"), help="folder for REPRODUCTION.md and figures/repro/")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes for the episodes")
    ap.add_argument("--commit", default=None,
                    help="the commit to name in the report, for a run outside a git checkout (a `git archive` "
                         "export); default: git's HEAD here")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rev = args.commit or _git_rev()  # before anything is written
    out_dir = FsPath(args.out)
    fig_dir = out_dir / "figures" / "repro"
    fig_dir.mkdir(parents=True, exist_ok=True)

    def log(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:6.0f} s] {msg}", flush=True)

    log("section 2: global planning")
    g = run_global(args.quick, log)
    log("Fig 10: trackers")
    tr = run_tracking(args.quick, log)
    log("section 5: the stack in the scenarios")
    sc = run_scenarios(args.quick, log, args.workers)
    claims = global_claims(g) + tracking_claims(tr) + scenario_claims(sc) + table3_claims(sc)
    log("figures")
    for fn, data, name in ((fig_table2, g, "table2.png"), (fig_map, g, "fig5_map.png"),
                           (fig_variants, g, "eq2_variants.png"), (fig_traces, tr, "fig10_traces.png"),
                           (fig_sweep, tr, "fig10_sweep.png"), (fig_section5, sc, "section5.png"),
                           (fig_table3, sc, "table3.png")):
        fn(data, fig_dir / name)
        log(f"  {name}")
    report = write_report(out_dir, claims, g, tr, sc, args, time.perf_counter() - t0, rev)
    for c in claims:
        print(f"  {c.key:28s} {c.verdict}")
    log(f"wrote {report} and {len(list(fig_dir.glob('*.png')))} figures")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
