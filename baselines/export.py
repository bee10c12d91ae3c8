"""Ship a trained run into ``baselines/models/``, and draw the learning curves of runs.

    python -m baselines.export runs/mix__ppo__0__1797217393 --name ppo_mix_seed0
    python -m baselines.export --curves runs/mix__ppo__0__* runs/mix__sac__0__*
    python -m baselines.export --harness results/records.jsonl   # per-scenario results into NAME.json

A shipped model is ``NAME.zip`` (the run's best model by the held-out evaluation), its observation
statistics ``NAME.obs_norm.json``, its env options and recipe ``NAME.env.json`` (required: what it
observes and how it acts, and whether it normalised; :mod:`baselines.sb3_policy`) and its training
record ``NAME.json`` (the exact command, steps, wall time, seed, hyperparameters, every
evaluation), so ``evaluate.py --policy ppo:NAME.zip`` needs no training.

``--curves`` labels each run ``{algo} seed {seed}`` as its ``config.json`` records them (``--labels``
to choose); a run stopped before its first evaluation is drawn with its training episodes only, and
stderr says so; with no run that has an evaluation it draws nothing and exits 1.

``--harness RECORDS`` adds the per-scenario results of the records of models in ``--dest`` (the
``ppo:shipped`` / ``sac:shipped`` records count for the model that name stands for) to their
``NAME.json``; it names on stderr every policy it skipped and why, and exits 1 if it changed nothing.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np

from baselines.sessions import read_json_object

MODELS_DIR = Path(__file__).resolve().parent / "models"


class NoEvaluationError(FileNotFoundError):
    """A run folder without ``eval/evaluations.npz``: stopped before its first evaluation (or not a run)."""


def evaluations(run_dir: Path) -> dict[str, np.ndarray]:
    """The run's held-out evaluations: timesteps, mean reward, success rate (per evaluation).

    :class:`NoEvaluationError` (a ``FileNotFoundError``) names the run if it has none yet."""
    run_dir = Path(run_dir)
    npz = run_dir / "eval" / "evaluations.npz"
    if not run_dir.is_dir():
        raise FileNotFoundError(f"run {run_dir}: no such folder")
    if not npz.is_file():
        raise NoEvaluationError(f"run {run_dir} has no evaluation yet (no eval/evaluations.npz: it stopped "
                                "before its first, which comes after --eval-every steps)")  # fmt: skip
    d = np.load(npz)
    out = {"timesteps": d["timesteps"], "mean_reward": d["results"].mean(axis=1)}
    out["std_reward"] = d["results"].std(axis=1)
    if "successes" in d:
        out["success_rate"] = d["successes"].mean(axis=1)
    return out


def eval_episode_count(run_dir: Path) -> int:
    """The episodes of each of the run's held-out evaluations (its ``--n-eval-episodes``), from its
    ``eval/evaluations.npz`` (:func:`evaluations`' errors where it has none)."""
    evaluations(run_dir)
    with np.load(Path(run_dir) / "eval" / "evaluations.npz") as d:
        return int(d["results"].shape[1])


def training_episodes(run_dir: Path) -> dict[str, np.ndarray]:
    """The run's training episodes (Monitor CSVs, every env and session) in the order they ended.

    ``steps``: env steps of the run when the episode ended (a resumed session starts at the step of
    its checkpoint, ``monitor/from_{steps}``); ``reward``, ``success``, and ``scenario`` (the mix).
    """
    import csv

    rows: list[tuple[int, float, float, float, str]] = []  # (session start, t, length, reward, ...)
    for session in sorted(Path(run_dir, "monitor").glob("from_*")):
        start = int(session.name.split("_", 1)[1])
        for f in session.glob("*.monitor.csv"):
            lines = f.read_text().splitlines()[1:]  # line 0: Monitor's JSON header
            for r in csv.DictReader(lines):
                rows.append((start, float(r["t"]), int(r["l"]), float(r["r"]), r.get("is_success", ""),
                             r.get("scenario_id", "")))  # fmt: skip
    rows.sort(key=lambda r: (r[0], r[1]))
    steps, done, start_prev = [], 0, None
    for start, _, length, *_ in rows:
        if start != start_prev:
            done, start_prev = start, start
        done += length
        steps.append(done)
    return {
        "steps": np.asarray(steps, dtype=np.int64),
        "reward": np.asarray([r[3] for r in rows], dtype=float),
        "success": np.asarray([r[4] == "True" for r in rows], dtype=float),
        "scenario": np.asarray([r[5] for r in rows]),
    }


def export_run(run_dir: str | Path, name: str, dest: str | Path = MODELS_DIR, which: str = "best") -> Path:
    """Copy ``{which}_model.zip`` (+ statistics) to ``dest/NAME.zip`` with ``NAME.json``; returns the zip.

    ``which``: ``best``, ``final``, or a number of steps: the checkpoint of that step (its
    VecNormalize statistics written as ``NAME.obs_norm.json``; the run's env options beside it)."""
    run_dir, dest = Path(run_dir), Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    config = json.loads((run_dir / "config.json").read_text())
    ev = evaluations(run_dir)  # (a run with none yet is refused before anything is copied)
    if which.isdigit():
        algo = config.get("algo") or json.loads((run_dir / "train_record.json").read_text())["algo"]
        src = run_dir / "checkpoints" / f"{algo}_{int(which)}_steps.zip"
        label = f"checkpoints/{src.name}"
    else:
        src = run_dir / f"{which}_model.zip"
        label = f"{which}_model.zip"
    if not src.is_file():
        raise FileNotFoundError(f"{src} does not exist")
    out = dest / f"{name}.zip"
    shutil.copyfile(src, out)
    if which.isdigit():
        from baselines.sb3_policy import find_obs_norm

        norm = find_obs_norm(src)
        if norm is not None:
            out.with_suffix(".obs_norm.json").write_text(json.dumps(
                {"mean": norm.mean.tolist(), "var": norm.var.tolist(), "clip_obs": norm.clip_obs,
                 "epsilon": norm.epsilon, "norm_obs": True}))
        for env_side in (run_dir / "final_model.env.json", run_dir / "best_model.env.json"):
            if env_side.is_file():
                shutil.copyfile(env_side, out.with_suffix(".env.json"))
                break
    else:
        for side in (".obs_norm.json", ".env.json"):  # the statistics; the env options it sees and acts with
            if src.with_suffix(side).is_file():
                shutil.copyfile(src.with_suffix(side), out.with_suffix(side))
    record: dict[str, Any] = json.loads((run_dir / "train_record.json").read_text())
    record.update(
        {
            "shipped": f"{label} of run {run_dir.name}",
            "hyperparams": config["hyperparams"],
            "evaluations": {k: np.round(v, 4).tolist() for k, v in ev.items()},
            "zip_bytes": out.stat().st_size,
        }
    )
    if which == "best":
        i = int(np.argmax(ev["mean_reward"]))
        record["shipped_eval"] = {k: float(v[i]) for k, v in ev.items()}
    record["machine"] = machine()
    out.with_suffix(".json").write_text(json.dumps(record, indent=2))
    return out


def machine() -> str:
    import os
    import platform

    import torch

    cpu = f"{os.cpu_count()} CPU cores ({platform.machine()}, {platform.system()}), no GPU"
    return f"{cpu}, torch {torch.__version__} on 1 thread; the cores shared with other jobs"


def _harness_model(policy: str, dest: Path) -> tuple[Path | None, str]:
    """The model file in ``dest`` a record's policy ran (``ppo:shipped`` is the shipped model it
    stands for, :func:`baselines.sb3_policy.shipped_model`), or None and why it is not one."""
    name, _, arg = policy.partition(":")
    if name not in ("ppo", "sac", "td3") or not arg:
        return None, "not a saved model"
    if arg == "shipped":
        from baselines.sb3_policy import MODELS_DIR as SHIPPED_DIR
        from baselines.sb3_policy import shipped_model

        if dest != SHIPPED_DIR.resolve():
            return None, f"'{name}:shipped' is a model of {SHIPPED_DIR}, not of --dest {dest}"
        try:
            path = shipped_model(name).resolve()
        except FileNotFoundError as e:
            return None, str(e)
    else:
        path = Path(arg).resolve()
    if path.parent != dest:
        return None, f"not a model in {dest}"
    if not path.with_suffix(".json").is_file():
        return None, f"no training record {path.with_suffix('.json').name} beside it"
    return path, ""


def add_harness_eval(
    records_jsonl: str | Path, dest: str | Path = MODELS_DIR, skipped: dict[str, str] | None = None
) -> list[Path]:
    """Per-scenario harness results of every shipped model in ``records_jsonl`` into its ``NAME.json``
    (``ppo:shipped`` records count for the model ``ppo:shipped`` stands for now); ``skipped`` is
    given each other policy of the records, with the reason (a planner, a model elsewhere, ...)."""
    from harness.runner import read_records

    dest = Path(dest).resolve()
    if not Path(records_jsonl).is_file():
        raise ValueError(f"no records file at {records_jsonl}")
    rows, cut, damaged = read_records(records_jsonl)  # (the harness's one reader, its checks)
    if cut or damaged:
        n, _, problems = damaged[0] if damaged else (cut[0], None, ["not JSON (cut by a kill?)"])
        raise ValueError(f"{records_jsonl}: line {n} is not a usable record ({'; '.join(problems)}); "
                         f"{len(cut) + len(damaged)} such line(s): rerun the sweep with the same --out to redo "
                         "their episodes, then delete the lines")
    by_model: dict[Path, list[dict[str, Any]]] = {}
    for r in rows:
        if "error" in r:  # (an episode that ended in an error has no verdict to add)
            if skipped is not None:
                skipped.setdefault(f"{r['policy']} (error records)", "they are no verdicts")
            continue
        model, why = _harness_model(r["policy"], dest)
        if model is not None:
            by_model.setdefault(model, []).append(r)
        elif skipped is not None:
            skipped.setdefault(r["policy"], why)
    done = []
    for model, recs in sorted(by_model.items()):
        table: dict[str, dict[str, Any]] = {}
        for sc in sorted({r["scenario"] for r in recs}):
            rs = [r for r in recs if r["scenario"] == sc]
            table[sc] = {
                "seeds": sorted(int(r["seed"]) for r in rs),
                "passed": sum(bool(r["passed"]) for r in rs),
                "goal_reached": sum(bool(r["success"]) for r in rs),
                "contact": sum(bool(r["collision"]) for r in rs),
                "route_completion_mean": round(float(np.mean([r["route_completion"] for r in rs])), 3),
            }
        note = model.with_suffix(".json")
        record = json.loads(note.read_text())
        record["harness_eval"] = {"records": str(records_jsonl), "per_scenario": table}
        note.write_text(json.dumps(record, indent=2))
        done.append(note)
    return done


def _rolling(x: np.ndarray, n: int) -> np.ndarray:
    c = np.cumsum(np.insert(x, 0, 0.0))
    k = np.minimum(np.arange(1, len(x) + 1), n)
    return (c[1:] - c[np.arange(1, len(x) + 1) - k]) / k


def run_label(run_dir: str | Path) -> str:
    """``{algo} seed {seed}`` as the run recorded them (``config.json``'s arguments, else
    ``train_record.json``), else read off a default folder name ``{env}__{algo}__{seed}__{time}``,
    else the folder's name (``train.py --run-name NAME``, a run that recorded nothing yet)."""
    run_dir = Path(run_dir)
    for rec in (read_json_object(run_dir / "config.json").get("args"), read_json_object(run_dir / "train_record.json")):
        if isinstance(rec, dict) and rec.get("algo") and rec.get("seed") is not None:
            return f"{rec['algo']} seed {rec['seed']}"
    parts = run_dir.name.split("__")
    return f"{parts[1]} seed {parts[2]}" if len(parts) == 4 and parts[1] and parts[2].isdigit() else run_dir.name


def curve_labels(run_dirs: list[Path]) -> list[str]:
    """:func:`run_label` of each run, with its folder's name where runs share one, its path where
    those are the same too (folders of one name in other places)."""
    names = [run_label(rd) for rd in run_dirs]
    labels = [f"{n} ({rd.name})" if names.count(n) > 1 else n for n, rd in zip(names, run_dirs, strict=True)]
    return [f"{n} ({rd})" if labels.count(lab) > 1 else lab for n, lab, rd in zip(names, labels, run_dirs, strict=True)]


def plot_curves(
    run_dirs: list[str | Path],
    out_png: str | Path,
    labels: list[str] | None = None,
    title: str | None = None,
    skipped: dict[str, str] | None = None,
) -> Path:
    """Held-out mean reward and success rate over training steps, one line per run; and the training
    episodes' success rate (rolling mean over 200 episodes, every scenario of the mix).

    Labels: ``labels``, else :func:`curve_labels`. A run
    with no evaluation yet (stopped before its first) has no held-out lines, only its training
    episodes; ``skipped`` is given it, with a line that says so. :class:`NoEvaluationError` if no run
    has an evaluation (nothing is drawn), ``FileNotFoundError`` for a folder that does not exist."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dirs = [Path(rd) for rd in run_dirs]
    for rd in run_dirs:
        if not rd.is_dir():
            raise FileNotFoundError(f"run {rd}: no such folder")
    if labels is None:
        labels = curve_labels(run_dirs)
    evs: list[dict[str, np.ndarray] | None] = []
    why: dict[str, str] = {}
    for rd in run_dirs:
        try:
            evs.append(evaluations(rd))
        except NoEvaluationError as e:
            evs.append(None)
            why[str(rd)] = str(e)
    if all(ev is None for ev in evs):
        raise NoEvaluationError("; ".join(why.values()) + ": no learning curve to draw")
    fig, (ax_r, ax_s, ax_t) = plt.subplots(1, 3, figsize=(16, 4.3))
    for k, (rd, ev, label) in enumerate(zip(run_dirs, evs, labels, strict=True)):
        color = f"C{k % 10}"  # (one colour per run in every panel, with or without its evaluations)
        if ev is not None:
            t = ev["timesteps"] / 1e3
            ax_r.plot(t, ev["mean_reward"], marker="o", ms=3, color=color, label=label)
            ax_r.fill_between(t, ev["mean_reward"] - ev["std_reward"], ev["mean_reward"] + ev["std_reward"],
                              color=color, alpha=0.1)  # fmt: skip
            if "success_rate" in ev:
                ax_s.plot(t, ev["success_rate"], marker="o", ms=3, color=color, label=label)
        tr = training_episodes(rd)
        if len(tr["steps"]):
            ax_t.plot(tr["steps"] / 1e3, _rolling(tr["success"], 200), color=color, label=label)
        if ev is None and skipped is not None:
            drawn = "its training episodes are drawn" if len(tr["steps"]) else "it has no training episode either"
            skipped[str(rd)] = f"{why[str(rd)]}: its held-out curves are left out, {drawn}"
    ax_r.set(xlabel="training steps (thousands)", ylabel="episode reward (held-out, mean +/- sd)")
    counts = sorted({eval_episode_count(rd) for rd, ev in zip(run_dirs, evs, strict=True)
                     if ev is not None and "success_rate" in ev})  # fmt: skip
    episodes = f"{' or '.join(map(str, counts))} held-out episode{'s' if counts != [1] else ''}" if counts \
        else "held-out"  # (the runs' --n-eval-episodes, from their evaluations)
    ax_s.set(xlabel="training steps (thousands)", ylabel=f"success rate ({episodes})", ylim=(-0.05, 1.05))
    ax_t.set(xlabel="training steps (thousands)", ylabel="success rate (training episodes, last 200)",
             ylim=(-0.05, 1.05))  # fmt: skip
    for ax in (ax_r, ax_s, ax_t):
        ax.grid(alpha=0.3)
    ax_s.legend(fontsize=8)
    if why:  # (a run without evaluations is in this panel only)
        ax_t.legend(fontsize=8)
    fig.suptitle(title or "Scenario mix: held-out evaluation (EvalCallback, deterministic) and training episodes")
    fig.tight_layout()
    fig.savefig(out_png, dpi=100)
    plt.close(fig)
    return Path(out_png)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="*", help="run folders")
    ap.add_argument("--name", help="shipped model name (one run): NAME.zip, NAME.json")
    ap.add_argument("--which", default="best", help="the model to ship: best, final, or a checkpoint's steps")
    ap.add_argument("--dest", default=str(MODELS_DIR), help="where shipped models go")
    ap.add_argument("--curves", action="store_true", help="plot the runs' learning curves instead of exporting")
    ap.add_argument("--harness", metavar="RECORDS", help="add a harness sweep's per-scenario results to NAME.json")
    ap.add_argument("--out", default=str(MODELS_DIR / "learning_curves.png"), help="the curves' PNG")
    ap.add_argument("--labels", help="comma-separated legend labels, one per run (default: algo and seed)")
    args = ap.parse_args(argv)
    if args.harness:
        skipped: dict[str, str] = {}
        try:
            done = add_harness_eval(args.harness, args.dest, skipped)
        except ValueError as e:  # (no such file; a cut or damaged line: the harness reader's words)
            print(f"baselines.export: error: {e}", file=sys.stderr)
            return 1
        for p in done:
            print(p)
        for policy, why in skipped.items():
            print(f"baselines.export: skipped the records of {policy}: {why}", file=sys.stderr)
        if not done:
            print(f"baselines.export: error: no record of {args.harness} is of a model in {args.dest}; "
                  "nothing was changed", file=sys.stderr)
            return 1
        return 0
    if args.curves:
        labels = args.labels.split(",") if args.labels else None
        if labels is not None and len(labels) != len(args.runs):
            ap.error(f"--labels names {len(labels)} runs, {len(args.runs)} given")
        no_eval: dict[str, str] = {}
        try:
            png = plot_curves(args.runs, args.out, labels, skipped=no_eval)
        except FileNotFoundError as e:  # (a folder that is not there; no run with an evaluation)
            print(f"baselines.export: error: {e}", file=sys.stderr)
            return 1
        for msg in no_eval.values():
            print(f"baselines.export: {msg}", file=sys.stderr)
        print(png)
        return 0
    if len(args.runs) != 1 or not args.name:
        ap.error("export takes one run folder and --name")
    if args.which not in ("best", "final") and not args.which.isdigit():
        ap.error(f"--which takes best, final or a number of steps, got {args.which!r}")
    try:
        print(export_run(args.runs[0], args.name, args.dest, args.which))
    except FileNotFoundError as e:  # (no such model or checkpoint; a run with no evaluation yet)
        print(f"baselines.export: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
