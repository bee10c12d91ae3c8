"""Aggregate tables (Markdown, CSV) and figures from sweep records and traces.

Aggregates give, per policy and scenario, the pass and success rates and the mean of each figure
with a 95% interval over seeds (Student t; ours). Figures (matplotlib, PNG): gap and speed over
time per scenario with the policies side by side (the paper's Figs 12-17), a top-down plot of the
route and trajectories (Fig 5), and a frame strip of one episode from the env's renderer.
"""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: (record key, column title, format)
TABLE_COLUMNS = (
    ("min_gap_person_m", "min gap person (m)", "{:.2f}"),
    ("min_gap_agv_m", "min gap AGV (m)", "{:.2f}"),
    ("decel_gap_m", "gap at decel. (m)", "{:.2f}"),
    ("stop_margin_m", "stop margin (m)", "{:.2f}"),
    ("tracking_error_max_m", "max tracking error (m)", "{:.3f}"),
    ("xte_max_m", "max XTE to route (m)", "{:.3f}"),
    ("route_completion", "completion", "{:.2f}"),
    ("time_to_goal_s", "time to goal (s)", "{:.1f}"),
    ("safety_cost", "safety cost", "{:.1f}"),
    ("act_ms_median", "policy ms/step", "{:.2f}"),
)


def mean_ci(values: Sequence[float | None]) -> tuple[float | None, float | None, int]:
    """Mean and the half-width of its 95% interval (Student t) over the finite values."""
    a = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return None, None, 0
    if a.size == 1:
        return float(a[0]), None, 1
    from scipy import stats

    half = float(stats.t.ppf(0.975, a.size - 1) * a.std(ddof=1) / math.sqrt(a.size))
    return float(a.mean()), half, int(a.size)


def aggregate(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in records:
        if "error" not in r:
            groups[(r["scenario"], r["policy"])].append(r)
    errors = defaultdict(int)
    for r in records:
        if "error" in r:
            errors[(r["scenario"], r["policy"])] += 1
    rows = []
    for (scen, pol), rs in sorted(groups.items()):
        row: dict[str, Any] = {
            "scenario": scen,
            "policy": pol,
            "episodes": len(rs),
            "errors": errors.get((scen, pol), 0),
            "pass_rate": float(np.mean([bool(r["passed"]) for r in rs])),
            "success_rate": float(np.mean([bool(r["success"]) for r in rs])),
            "collision_rate": float(np.mean([bool(r["collision"]) for r in rs])),
        }
        for key, *_ in TABLE_COLUMNS + (
            ("route_completion", "", ""),
            ("near_misses", "", ""),
            ("time_in_2m_zone_s", "", ""),
            ("min_ttc_s", "", ""),
            ("path_efficiency", "", ""),
            ("xte_mean_m", "", ""),
            ("peak_jerk_mps3", "", ""),
            ("peak_steer_rate_degps", "", ""),
            ("plan_ms_p95", "", ""),
            ("stalled_time_s", "", ""),
        ):
            m, h, n = mean_ci([r.get(key) for r in rs])
            row[key] = m
            row[f"{key}_ci95"] = h
            row[f"{key}_n"] = n
        row["failed_seeds"] = [r["seed"] for r in rs if not r["passed"]]
        row["first_failure"] = next((r["reasons"][0] for r in rs if not r["passed"] and r["reasons"]), "")
        rows.append(row)
    return rows


def _fmt(row: dict, key: str, fmt: str) -> str:
    m, h = row.get(key), row.get(f"{key}_ci95")
    if m is None:
        return "-"
    return fmt.format(m) + (f" ± {fmt.format(h)}" if h is not None else "")


def markdown_table(rows: Sequence[dict[str, Any]]) -> str:
    head = ["scenario", "policy", "n", "pass", "success", "contact"] + [t for _, t, _ in TABLE_COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [
            r["scenario"],
            r["policy"],
            str(r["episodes"]),
            f"{r['pass_rate']:.0%}",
            f"{r['success_rate']:.0%}",
            f"{r['collision_rate']:.0%}",
        ]
        cells += [_fmt(r, k, f) for k, _, f in TABLE_COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_tables(records: Sequence[dict[str, Any]], out: str | Path) -> list[dict[str, Any]]:
    out = Path(out)
    rows = aggregate(records)
    md = markdown_table(rows)
    fails = [
        f"- {r['policy']} on {r['scenario']}: seeds {r['failed_seeds']} fail; first reason: {r['first_failure']}"
        for r in rows
        if r["failed_seeds"]
    ]
    (out / "summary.md").write_text(
        "Mean ± 95% interval over seeds (Student t); '-' where no episode had the figure.\n\n"
        + md
        + ("\nFailures:\n" + "\n".join(fails) + "\n" if fails else "")
    )
    keys = list(rows[0].keys()) if rows else []
    with open(out / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (json.dumps(v) if isinstance(v, list) else v) for k, v in r.items()})
    return rows


# ---------------------------------------------------------------------- figures
def _load_traces(out: Path) -> dict[tuple[str, str], tuple[int, list[dict]]]:
    """(scenario, policy) -> (seed, trace) of the lowest seed with a saved trace."""
    found: dict[tuple[str, str], tuple[int, list[dict]]] = {}
    for p in sorted((out / "traces").glob("*.json")):
        pol, scen, seed = p.stem.rsplit("__", 2)
        key = (scen, pol)
        if key not in found or int(seed) < found[key][0]:
            found[key] = (int(seed), json.loads(p.read_text()))
    return found


def write_figures(records: Sequence[dict[str, Any]], out: str | Path, strip: bool = True) -> list[Path]:
    """Gap/speed-over-time per scenario, a top-down trajectory plot per scenario, a frame strip."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:  # pragma: no cover
        raise ImportError("figures need matplotlib: pip install 'greenspray[viz]'") from e
    out = Path(out)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    traces = _load_traces(out)
    written = []
    for scen in sorted({s for s, _ in traces}):
        pols = sorted(p for s, p in traces if s == scen)
        fig, (ax_g, ax_v) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
        for pol in pols:
            seed, tr = traces[(scen, pol)]
            t = [r["time_s"] for r in tr]
            gap = [r["long_gap_m"] if r["long_gap_m"] is not None else np.nan for r in tr]
            ax_g.plot(t, gap, label=f"{pol} (seed {seed})")
            ax_v.plot(t, [r["speed_mps"] * 3.6 for r in tr], label=pol)
        for y, lab in ((2.0, "Ds 2.0 m"), (1.2, "stop 1.2 m"), (1.0, "follow 1.0 m")):
            ax_g.axhline(y, ls="--", lw=0.8, color="grey")
            ax_g.text(0, y, lab, fontsize=7, va="bottom", color="grey")
        ax_g.set_ylim(0, 8)
        ax_g.set_ylabel("longitudinal gap (m)")
        ax_v.set_ylabel("speed (km/h)")
        ax_v.set_xlabel("time (s)")
        ax_g.set_title(f"{scen}: gap and speed over time")
        ax_g.legend(fontsize=8)
        fig.tight_layout()
        p = fig_dir / f"{scen}_gap_speed.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)
        written.append(_topdown(plt, scen, pols, traces, fig_dir))
    if strip and traces:
        # one episode of the paper's stack where something happens (lateral-crossing if swept)
        keys = sorted(traces, key=lambda k: (k[1] != "stack", k[0] != "lateral-crossing", k))
        scen, pol = keys[0]
        written.append(frame_strip(scen, pol, traces[(scen, pol)][0], fig_dir / f"{scen}_{pol}_strip.png"))
    return written


def _topdown(plt, scen: str, pols: list[str], traces, fig_dir: Path) -> Path:
    from harness.runner import make_env

    env = make_env(scen)
    seed = traces[(scen, pols[0])][0]
    env.reset(seed=seed)
    lay = env.unwrapped.layout
    fig, ax = plt.subplots(figsize=(9, 9 * lay.hall_width_m / lay.hall_length_m + 0.8))
    for kind, b in lay.obstacles():
        xs, ys = zip(*b.corners(), strict=True)
        ax.fill(xs, ys, color={"bed": "#4c9141", "pillar": "#555", "clutter": "#a06e3c"}[kind])
    rx, ry = env.unwrapped.route.xy.T
    ax.plot(rx, ry, "--", color="#3c5ac8", lw=1, label="route")
    for pol in pols:
        _, tr = traces[(scen, pol)]
        ax.plot([r["x_m"] for r in tr], [r["y_m"] for r in tr], lw=1.5, label=pol)
    ax.set_xlim(0, lay.hall_length_m)
    ax.set_ylim(0, lay.hall_width_m)
    ax.set_aspect("equal")
    ax.set_title(f"{scen}: route and driven trajectories (rear axle)")
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    p = fig_dir / f"{scen}_topdown.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    env.close()
    return p


def frame_strip(scenario: str, policy: str, seed: int, path: Path, n_frames: int = 4) -> Path:
    """Replay one episode with the env's renderer and save ``n_frames`` frames side by side."""
    import matplotlib.pyplot as plt

    from harness.policy import make_policy
    from harness.runner import make_env

    env = make_env(scenario, render_mode="rgb_array")
    pol = make_policy(policy)
    obs, info = env.reset(seed=seed)
    pol.reset(obs, info)
    frames, times = [], []
    max_steps = 400
    picks = set(np.linspace(0, 80, n_frames).astype(int))
    for k in range(max_steps):
        if k in picks:
            overlay = getattr(pol, "overlay", None)
            if overlay:
                env.unwrapped.set_overlay(**overlay())
            frames.append(env.render())
            times.append(info.get("time_s", 0.0))
        obs, _, term, trunc, info = env.step(pol.act(obs, info))
        if term or trunc or len(frames) == n_frames:
            break
    fig, axes = plt.subplots(len(frames), 1, figsize=(9, 2.6 * len(frames)))
    for ax, fr, t in zip(np.atleast_1d(axes), frames, times, strict=True):
        ax.imshow(fr)
        ax.set_axis_off()
        ax.set_title(f"{scenario} / {policy} / seed {seed}: t = {t:.1f} s", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    env.close()
    return path
