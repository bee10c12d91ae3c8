"""Fig 10 on the kinematic cart: pure pursuit, Stanley, LQR and MPC side by side.

Scenarios (shapes and speeds ours, where the paper gives none):
  * a 1 m lane change (quintic, over 4 m) at 4 km/h, as Fig 10, and at 2 km/h;
  * a headland U-turn between two adjacent aisles 2.6 m apart (1.0 m beds, 1.6 m aisles, the turn
    inside the 4 m headland), curvature ramped over 0.8 m, at the 2 km/h turning cap (Table 4)
    and at the 4 km/h cruise speed;
  * the greenhouse route: down a 24 m aisle, U-turn, back up the next, at cruise (4 km/h), once on
    the whole route and once with a fresh 4 m window of it handed over each step, as the stack's
    local planner does;
  * a 0.5 m, 15 deg offset start on a straight aisle at cruise (how fast each converges, Fig 10a).
Each controller drives the closed-loop bench of ``planners.tracking_sim`` (rear axle, 10 Hz control,
50 Hz integration, 35 deg / 60 deg/s steering limits). Per run: lateral error of the rear axle
(max, RMS), distance travelled until the error stays under 5 cm, peak commanded steering angle,
peak commanded steering rate (change between control steps over the period), and the time of
one ``steer()`` call: the run's inputs are replayed through a fresh controller ``--repeat`` times
(default 5) and the best replay's median over steps is reported (as ``timeit`` takes the best),
which keeps other load on the machine out of the figure. With a new path object each step (the
window row) that time includes adopting the path: finding the nearest sample (a forward walk from the start proven against the rest by arc length, or a full scan where that proof fails) and list copies.

Targets (issue 6): per step pure pursuit < 10 us, Stanley < 20 us, LQR < 50 us, MPC < 2 ms; pure
pursuit's lateral error <= 0.15 m (section 6) on the greenhouse route at cruise speed.

Run: .venv/bin/python benchmarks/tracking.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import math
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from planners.control import make_tracker
from planners.tracking_sim import (
    TrackingResult,
    aisle_route_path,
    lane_change_path,
    lateral_error_m,
    simulate,
    straight_path,
    u_turn_path,
)
from planners.types import CartState, Path

CRUISE_MPS = 4.0 / 3.6
TURN_MPS = 2.0 / 3.6
CONTROL_DT_S = 0.1
NAMES = ("pure_pursuit", "stanley", "lqr", "mpc")
TIME_TARGET_S = {"pure_pursuit": 10e-6, "stanley": 20e-6, "lqr": 50e-6, "mpc": 2e-3}
TRACKING_TARGET_M = 0.15
SETTLE_BAND_M = 0.05


@dataclass(frozen=True)
class Scenario:
    name: str
    path: Path
    speed_mps: float
    start: CartState
    local_window_m: float | None = None  # hand over a fresh window of the path each step


def _on_path_start(path: Path, speed: float, lateral_m: float = 0.0, dh: float = 0.0) -> CartState:
    h = float(path.heading_rad[0])
    return CartState(float(path.x_m[0]) - lateral_m * math.sin(h),
                     float(path.y_m[0]) + lateral_m * math.cos(h), h + dh, speed)


def scenarios() -> list[Scenario]:
    lane = lane_change_path(offset_m=1.0, change_length_m=4.0)
    turn = u_turn_path(spacing_m=2.6, ramp_m=0.8, lead_in_m=3.0, lead_out_m=3.0)
    route = aisle_route_path(aisle_length_m=24.0, spacing_m=2.6, ramp_m=0.8)
    aisle = straight_path(15.0)
    return [
        Scenario("lane change 1 m, 4 km/h", lane, CRUISE_MPS, _on_path_start(lane, CRUISE_MPS)),
        Scenario("lane change 1 m, 2 km/h", lane, TURN_MPS, _on_path_start(lane, TURN_MPS)),
        Scenario("headland U-turn, 2 km/h", turn, TURN_MPS, _on_path_start(turn, TURN_MPS)),
        Scenario("headland U-turn, 4 km/h", turn, CRUISE_MPS, _on_path_start(turn, CRUISE_MPS)),
        Scenario("route, 4 km/h", route, CRUISE_MPS, _on_path_start(route, CRUISE_MPS)),
        Scenario("route, 4 km/h, 4 m window/step", route, CRUISE_MPS,
                 _on_path_start(route, CRUISE_MPS), local_window_m=4.0),
        Scenario("offset 0.5 m 15 deg, 4 km/h", aisle, CRUISE_MPS,
                 _on_path_start(aisle, CRUISE_MPS, 0.5, math.radians(15.0))),
    ]


def _window_fn(route: Path, length_m: float) -> Callable[[int, CartState], Path]:
    def window(_step: int, state: CartState) -> Path:
        _, s = lateral_error_m(route.xy, state.x_m, state.y_m)
        idx = np.nonzero((route.s_m >= s - 0.3) & (route.s_m <= s + length_m))[0]
        if len(idx) < 2:
            idx = np.arange(len(route) - 2, len(route))
        sub = route.s_m[idx]
        return Path(route.x_m[idx].copy(), route.y_m[idx].copy(), route.heading_rad[idx].copy(),
                    route.curvature_per_m[idx].copy(), sub - sub[0])

    return window


def _settle_m(res: TrackingResult) -> float:
    """Distance driven until the error stays inside the band; NaN for a start on the path."""
    if abs(res.lateral_error_m[0]) <= SETTLE_BAND_M:
        return math.nan
    bad = np.nonzero(np.abs(res.lateral_error_m) > SETTLE_BAND_M)[0]
    if len(bad) == 0:
        return 0.0
    k = int(bad[-1]) + 1
    if k >= len(res.t_s):
        return math.inf
    return float(np.sum(res.speed_mps[:k]) * CONTROL_DT_S)


@dataclass(frozen=True)
class Row:
    scenario: str
    controller: str
    e_max_m: float
    e_rms_m: float
    settle_m: float
    steer_max_deg: float
    rate_max_degps: float
    t_med_s: float
    reached_end: bool


def _replay_median_s(name: str, states: list[CartState], paths: list[Path], repeat: int) -> float:
    """Median time of one steer() call over the run's inputs, best of ``repeat`` replays."""
    best = math.inf
    clock = time.perf_counter_ns
    for _ in range(repeat):
        ctrl = make_tracker(name)
        ts = []
        for st, p in zip(states, paths, strict=True):
            t0 = clock()
            ctrl.steer(st, p)
            ts.append(clock() - t0)
        best = min(best, float(np.median(ts)) * 1e-9)
    return best


def run(sc: Scenario, name: str, repeat: int) -> Row:
    window = None if sc.local_window_m is None else _window_fn(sc.path, sc.local_window_m)
    res = simulate(make_tracker(name), sc.path, sc.start, sc.speed_mps, path_for_step=window)
    states = [CartState(*v) for v in zip(res.x_m.tolist(), res.y_m.tolist(),
                                         res.heading_rad.tolist(), res.speed_mps.tolist(),
                                         res.steer_rad.tolist(), strict=True)]
    paths = [sc.path if window is None else window(k, st) for k, st in enumerate(states)]
    t_med = _replay_median_s(name, states, paths, repeat)
    return Row(sc.name, name, res.max_abs_lateral_error_m, res.rms_lateral_error_m,
               _settle_m(res), math.degrees(res.peak_steer_rad),
               math.degrees(res.peak_steer_rate_radps(CONTROL_DT_S)), t_med, res.reached_end)


def _fmt_time(t: float) -> str:
    return f"{t * 1e6:8.1f} us" if t < 1e-3 else f"{t * 1e3:8.2f} ms"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="timing replays per cell (best median)")
    args = ap.parse_args()
    print(f"Fig 10 on the kinematic cart ({platform.processor() or platform.machine()}, "
          f"python {platform.python_version()}); lateral error at the rear axle")
    header = (f"{'scenario':33s} {'controller':12s} {'e_max m':>8s} {'e_rms m':>8s} "
              f"{'settle m':>8s} {'|d|max deg':>10s} {'rate deg/s':>10s} {'t/step':>11s} "
              f"{'target':>8s}")
    print(header)
    print("-" * len(header))
    rows: list[Row] = []
    for sc in scenarios():
        for name in NAMES:
            r = run(sc, name, args.repeat)
            rows.append(r)
            tgt = TIME_TARGET_S[name]
            verdict = "PASS" if r.t_med_s < tgt else "FAIL"
            end = "" if r.reached_end else "  (did not reach the end)"
            settle = "-" if math.isnan(r.settle_m) else f"{r.settle_m:.2f}"
            print(f"{r.scenario:33s} {r.controller:12s} {r.e_max_m:8.3f} {r.e_rms_m:8.3f} "
                  f"{settle:>8s} {r.steer_max_deg:10.1f} {r.rate_max_degps:10.1f} "
                  f"{_fmt_time(r.t_med_s)} <{_fmt_time(tgt).strip():>6s} {verdict}{end}")
        print()
    failures = 0
    print("Targets")
    for name in NAMES:
        worst = max(r.t_med_s for r in rows if r.controller == name)
        ok = worst < TIME_TARGET_S[name]
        failures += not ok
        print(f"  {name:12s} worst median time per step {_fmt_time(worst).strip():>9s} "
              f"(target < {_fmt_time(TIME_TARGET_S[name]).strip()}): {'PASS' if ok else 'FAIL'}")
    for r in rows:
        if r.controller == "pure_pursuit" and r.scenario.startswith("route"):
            ok = r.e_max_m <= TRACKING_TARGET_M and r.reached_end
            failures += not ok
            print(f"  pure pursuit max lateral error on '{r.scenario}': {r.e_max_m:.3f} m "
                  f"(target <= {TRACKING_TARGET_M} m): {'PASS' if ok else 'FAIL'}")
    print("Where pure pursuit stands (rank among the four, 1 = best)")
    metrics = [("e_max_m", "max error"), ("e_rms_m", "RMS error"), ("settle_m", "settling"),
               ("steer_max_deg", "peak angle"), ("rate_max_degps", "peak rate"),
               ("t_med_s", "time/step")]
    for sc in dict.fromkeys(r.scenario for r in rows):
        cell = {r.controller: r for r in rows if r.scenario == sc}
        ranks = []
        for attr, label in metrics:
            if math.isnan(getattr(cell["pure_pursuit"], attr)):
                continue
            vals = sorted(getattr(cell[n], attr) for n in NAMES)
            rank = 1 + sum(v < getattr(cell["pure_pursuit"], attr) - 1e-12 for v in vals)
            ranks.append(f"{label} {rank}")
        print(f"  {sc:33s} " + ", ".join(ranks))
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
