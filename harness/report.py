"""Aggregate tables (Markdown, CSV) and figures from sweep records and traces.

Aggregates give, per policy and scenario, the passes with the Wilson 95% interval of the pass
rate, the count of episodes of each failure type, the success and contact rates, the mean of each
figure with a 95% interval over seeds (Student t; ours), and the paper's timings beside the
measured ones. Names (of policies and scenarios) and trace files come from the records, never
from file names. Figures (matplotlib, PNG): gap and speed over time per scenario with the
policies side by side (the paper's Figs 12-17), a top-down plot of the route and trajectories
(Fig 5), and a frame strip of one episode from the env's renderer.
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

from scenarios.record import FAILURE_TYPES, TIMING_FIGURES, paper_figures, safety_config

#: (record key, column title, format)
TABLE_COLUMNS = (
    ("min_gap_person_m", "min gap person (m)", "{:.2f}"),
    ("min_gap_agv_m", "min gap AGV (m)", "{:.2f}"),
    ("decel_gap_m", "gap at decel. (m)", "{:.2f}"),
    ("stop_margin_m", "stop margin (m)", "{:.2f}"),
    ("xte_max_m", "max XTE to route (m)", "{:.3f}"),
    ("xte_plan_max_m", "max XTE to own plan (m)", "{:.3f}"),
    ("route_completion", "completion", "{:.2f}"),
    ("time_to_goal_s", "time to goal (s)", "{:.1f}"),
    ("safety_cost", "safety cost", "{:.1f}"),
    ("act_ms_median", "policy ms/step", "{:.2f}"),
)
#: further figures aggregated into summary.csv
EXTRA_COLUMNS = (
    "near_misses",
    "time_in_zone_s",
    "min_ttc_s",
    "path_efficiency",
    "xte_mean_m",
    "peak_jerk_mps3",
    "peak_steer_rate_degps",
    "plan_ms_p95",
    "stalled_time_s",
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


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score 95% interval of a pass rate of ``k`` in ``n`` (0 .. 1); (0, 1) for n = 0."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def failure_counts(records: Sequence[dict[str, Any]]) -> dict[str, int]:
    """Episodes with each failure type (an episode with two types counts once in each)."""
    out: dict[str, int] = {}
    for r in records:
        for t in dict.fromkeys(r.get("failure_types") or ()):
            out[t] = out.get(t, 0) + 1
    order = {t: i for i, t in enumerate(FAILURE_TYPES)}
    return dict(sorted(out.items(), key=lambda kv: order.get(kv[0], len(order))))


def aggregate(records: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in records:  # episodes on generated layouts ("oncoming@test:12") group by their template
        if "error" not in r:
            groups[(r.get("template") or r["scenario"], r["policy"])].append(r)
    errors = defaultdict(int)
    for r in records:
        if "error" in r:
            errors[(r.get("template") or r["scenario"].split("@")[0], r["policy"])] += 1
    rows = []
    for (scen, pol), rs in sorted(groups.items()):
        passes = sum(bool(r["passed"]) for r in rs)
        lo, hi = wilson(passes, len(rs))
        row: dict[str, Any] = {
            "scenario": scen,
            "policy": pol,
            "criteria": rs[0].get("criteria", scen),
            "episodes": len(rs),
            "errors": errors.get((scen, pol), 0),
            "passes": passes,
            "pass_rate": passes / len(rs),
            "pass_ci95_low": lo,
            "pass_ci95_high": hi,
            # (read where a record has them, as baselines.report reads them: harness.runner.record_problems)
            "success_rate": float(np.mean([bool(r.get("success")) for r in rs])),
            "collision_rate": float(np.mean([bool(r.get("collision")) for r in rs])),
            "contacts": sum(bool(r.get("collision")) for r in rs),
            "failures": failure_counts(rs),
        }
        for key in [k for k, *_ in TABLE_COLUMNS] + list(EXTRA_COLUMNS) + [k for k, _ in TIMING_FIGURES]:
            m, h, n = mean_ci([r.get(key) for r in rs])
            row[key] = m
            row[f"{key}_ci95"] = h
            row[f"{key}_n"] = n
            vals = [r[key] for r in rs if r.get(key) is not None]
            row[f"{key}_range"] = (min(vals), max(vals)) if vals else None
        row["safety"] = rs[0].get("safety")
        row["failed_seeds"] = [r["seed"] if "layout_index" not in r else f"{r['split']}:{r['layout_index']}/{r['seed']}"
                               for r in rs if not r["passed"]]
        row["first_failure"] = next((r["reasons"][0] for r in rs if not r["passed"] and r.get("reasons")), "")
        rows.append(row)
    return rows


def _fmt(row: dict, key: str, fmt: str) -> str:
    m, h = row.get(key), row.get(f"{key}_ci95")
    if m is None:
        return "-"
    return fmt.format(m) + (f" ± {fmt.format(h)}" if h is not None else "")


def pass_cell(row: dict[str, Any]) -> str:
    """``k/n (lo-hi %)``: passes and the Wilson 95% interval of the pass rate."""
    return f"{row['passes']}/{row['episodes']} ({100 * row['pass_ci95_low']:.0f}-{100 * row['pass_ci95_high']:.0f}%)"


def failures_cell(row: dict[str, Any]) -> str:
    return ", ".join(f"{t} {n}" for t, n in row["failures"].items()) or "-"


def markdown_table(rows: Sequence[dict[str, Any]]) -> str:
    head = ["scenario", "policy", "n", "pass (Wilson 95%)", "failure types (episodes)", "success", "contact"]
    head += [t for _, t, _ in TABLE_COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [
            r["scenario"],
            r["policy"],
            str(r["episodes"]),
            pass_cell(r),
            failures_cell(r),
            f"{r['success_rate']:.0%}",
            f"{r['collision_rate']:.0%}",
        ]
        cells += [_fmt(r, k, f) for k, _, f in TABLE_COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


_BOUND = {"stop_gap_m": ">= ", "min_follow_gap_m": ">= ", "xte_plan_max_m": "<= "}


def timings_table(rows: Sequence[dict[str, Any]]) -> str:
    """The paper's timings beside the measured ones (mean, and the range over seeds), for the
    scenarios the paper gives figures for; the verdict next to them."""
    head = ["scenario", "policy", "pass"] + [t for _, t in TIMING_FIGURES]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        paper = paper_figures(r["criteria"], safety_config(r.get("safety")))
        if not paper:
            continue
        cells = [r["scenario"], r["policy"], f"{r['passes']}/{r['episodes']}"]
        for key, _ in TIMING_FIGURES:
            m, rng = r.get(key), r.get(f"{key}_range")
            got = "-" if m is None else f"{m:.2f}"
            if rng and rng[0] != rng[1]:
                got += f" [{rng[0]:.2f}, {rng[1]:.2f}]"
            if key in paper:
                got += f" (paper {_BOUND.get(key, '')}{paper[key]:g})"
            cells.append(got)
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def head_to_head(rows: Sequence[dict[str, Any]]) -> str:
    """Scenarios x policies: passes with the Wilson 95% interval, the failure types (episodes),
    contacts and mean route completion per cell; a last row of the passes over all scenarios."""
    pols = list(dict.fromkeys(r["policy"] for r in rows))
    scens = sorted({r["scenario"] for r in rows})
    by = {(r["scenario"], r["policy"]): r for r in rows}
    lines = ["| scenario | " + " | ".join(pols) + " |", "|---|" + "---|" * len(pols)]
    for s in scens:
        cells = []
        for p in pols:
            r = by.get((s, p))
            if r is None:
                cells.append("-")
                continue
            done = r.get("route_completion")
            cells.append(
                f"{pass_cell(r)} pass; {failures_cell(r) if r['failures'] else 'no failure'}; "
                f"{r['contacts']} contact; completion {'-' if done is None else f'{done:.2f}'}"
            )
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    tot = []
    for p in pols:
        k = sum(by[(s, p)]["passes"] for s in scens if (s, p) in by)
        n = sum(by[(s, p)]["episodes"] for s in scens if (s, p) in by)
        lo, hi = wilson(k, n)
        tot.append(f"**{k}/{n}** ({100 * lo:.0f}-{100 * hi:.0f}%)")
    lines.append("| **passes** | " + " | ".join(tot) + " |")
    return "\n".join(lines) + "\n"


def write_tables(records: Sequence[dict[str, Any]], out: str | Path) -> list[dict[str, Any]]:
    out = Path(out)
    rows = aggregate(records)
    fails = [
        f"- {r['policy']} on {r['scenario']}: seeds {r['failed_seeds']} fail ({failures_cell(r)}); "
        f"first reason: {r['first_failure']}"
        for r in rows
        if r["failed_seeds"]
    ]
    (out / "summary.md").write_text(
        "Pass: passes / episodes and the Wilson 95% interval of the pass rate. Figures: mean ± 95% interval "
        "over seeds (Student t); '-' where no episode had the figure.\n\n"
        + head_to_head(rows)
        + "\n"
        + markdown_table(rows)
        + "\nThe paper's timings (docs/SPEC.md) beside the measured ones: mean [min, max] over seeds. "
        "They are shown, not judged: the pass rules are the criteria's.\n\n"
        + timings_table(rows)
        + ("\nFailures:\n" + "\n".join(fails) + "\n" if fails else "")
    )
    keys = list(rows[0].keys()) if rows else []
    with open(out / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (json.dumps(v) if isinstance(v, list | dict | tuple) else v) for k, v in r.items()})
    return rows


# ---------------------------------------------------------------------- figures
def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name).strip("_.") or "scenario"


def _load_traces(records: Sequence[dict[str, Any]], out: Path) -> dict[tuple[str, str], tuple[dict, list[dict]]]:
    """(scenario, policy) -> (record, trace) of the lowest seed with a saved trace; names come from
    the records, the trace file from the record's ``trace``."""
    found: dict[tuple[str, str], tuple[dict, list[dict]]] = {}
    for r in sorted((r for r in records if r.get("trace") and "error" not in r), key=lambda r: r["seed"]):
        key = (r["scenario"], r["policy"])
        p = out / r["trace"]
        if key not in found and p.is_file():
            found[key] = (r, json.loads(p.read_text()))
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
    traces = _load_traces(records, out)
    written = []
    for scen in sorted({s for s, _ in traces}):
        pols = sorted(p for s, p in traces if s == scen)
        fig, (ax_g, ax_v) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
        for pol in pols:
            rec, tr = traces[(scen, pol)]
            t = [r["time_s"] for r in tr]
            gap = [r["long_gap_m"] if r["long_gap_m"] is not None else np.nan for r in tr]
            ax_g.plot(t, gap, label=f"{pol} (seed {rec['seed']})")
            ax_v.plot(t, [r["speed_mps"] * 3.6 for r in tr], label=pol)
        sc = safety_config(traces[(scen, pols[0])][0].get("safety"))
        for y, lab in ((sc.safety_distance_m, "Ds"), (sc.stop_margin_m, "stop"), (sc.following_gap_m, "follow")):
            ax_g.axhline(y, ls="--", lw=0.8, color="grey")
            ax_g.text(0, y, f"{lab} {y:.1f} m", fontsize=7, va="bottom", color="grey")
        ax_g.set_ylim(0, 8)
        ax_g.set_ylabel("longitudinal gap (m)")
        ax_v.set_ylabel("speed (km/h)")
        ax_v.set_xlabel("time (s)")
        ax_g.set_title(f"{scen}: gap and speed over time")
        ax_g.legend(fontsize=8)
        fig.tight_layout()
        p = fig_dir / f"{_slug(scen)}_gap_speed.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)
        written.append(_topdown(plt, scen, pols, traces, fig_dir))
    if strip and traces:
        # one episode of the paper's stack where something happens (lateral-crossing if swept)
        keys = sorted(traces, key=lambda k: (k[1] != "stack", k[0] != "lateral-crossing", k))
        scen, pol = keys[0]
        path = fig_dir / f"{_slug(scen)}_{_slug(pol)}_strip.png"
        written.append(frame_strip(scen, pol, traces[(scen, pol)][0]["seed"], path))
    return written


def _topdown(plt, scen: str, pols: list[str], traces, fig_dir: Path) -> Path:
    from harness.runner import make_env

    env = make_env(scen)
    env.reset(seed=traces[(scen, pols[0])][0]["seed"])
    lay = env.unwrapped.layout
    fig, ax = plt.subplots(figsize=(9, min(9 * lay.hall_width_m / lay.hall_length_m, 14.0) + 0.8))
    for kind, b in lay.obstacles():
        xs, ys = zip(*b.corners(), strict=True)
        ax.fill(xs, ys, color={"bed": "#4c9141", "pillar": "#555", "clutter": "#a06e3c", "wall": "#282828"}[kind])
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
    p = fig_dir / f"{_slug(scen)}_topdown.png"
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
