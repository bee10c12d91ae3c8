"""Evaluate policies on the greenhouse scenarios: records, an aggregate table and figures.

    python evaluate.py                                   # the README's main job (see DEFAULT_POLICIES)
    python evaluate.py --policy stack --scenario all --seeds 0:20 --out results/
    python evaluate.py --policy stack:mpc,blind --scenario oncoming,route --seeds 0:5
    python evaluate.py --policy ppo:baselines/models/ppo_mix_seed0.zip --scenario all,my.toml
    python evaluate.py --policy stack,blind --layouts test:0:50 --seeds 0:2   # every template on 50 test layouts
    python evaluate.py --backend ray --workers 2                  # each episode a Ray task, local Ray instance
    python evaluate.py --backend ray --address HEAD_IP:6379       # on a running Ray cluster (README)

Re-running with the same --out skips the episodes already recorded (an interrupted sweep resumes,
and says what it found), whichever backend ran it. Ctrl-C or SIGTERM ends a sweep cleanly, keeping
every finished episode.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass

from harness.cli import HelpFormatter

#: the paper's stack, the blind baseline and the shipped RL policies, on the same scenarios and seeds
DEFAULT_POLICIES = "stack,blind,ppo:shipped,sac:shipped"


@dataclass
class Args:
    policy: str = DEFAULT_POLICIES
    scenario: str = "all"
    layouts: str = ""
    seeds: str = "0:3"
    out: str = "results"
    workers: int = 0
    trace: str = "first"
    no_figures: bool = False
    quiet: bool = False
    backend: str = "local"
    address: str | None = None


def parse_args(argv: list[str] | None = None) -> Args:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument(
        "--policy",
        default=Args.policy,
        help="comma-separated policies: stack[:pure_pursuit|stanley|lqr|mpc], blind, ppo:MODEL.zip, sac:MODEL.zip, "
        "td3:MODEL.zip (ppo:shipped, sac:shipped: the models shipped in baselines/models)",
    )
    ap.add_argument(
        "--scenario",
        default=Args.scenario,
        help="'all' (every bundled scenario), or comma-separated scenario names or paths to scenario files",
    )
    ap.add_argument(
        "--layouts",
        default=Args.layouts,
        help="SPLIT:A:B (e.g. test:0:50): run the --scenario templates on layouts A..B-1 of the generated "
        "train or test split instead of their bundled staging (records name the layout; the summary groups by "
        "template); each template runs on the layouts of the range it places on, each once",
    )
    ap.add_argument("--seeds", default=Args.seeds, help="seed range 'a:b' (b excluded) or list '1,2,3'")
    ap.add_argument("--out", default=Args.out, help="output folder (records.jsonl, summary.md/csv, figures/)")
    ap.add_argument(
        "--workers",
        type=int,
        default=Args.workers,
        help="worker processes, or a local Ray instance's CPUs (0: one per core)",
    )
    ap.add_argument(
        "--backend",
        default=Args.backend,
        choices=["local", "ray"],
        help="where the episodes run: local (a process pool) or ray (one Ray task per episode)",
    )
    ap.add_argument(
        "--address",
        default=None,
        help="--backend ray: a running Ray cluster's head, host:port (default: start a local instance on 127.0.0.1)",
    )
    ap.add_argument(
        "--trace",
        default=Args.trace,
        choices=["none", "first", "all"],
        help="keep per-step traces for no, the first, or every seed",
    )
    ap.add_argument("--no-figures", action="store_true", help="write records and tables only")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    return Args(**vars(ap.parse_args(argv)))


def _scenarios(spec: str) -> list[str]:
    """``all`` may stand beside other items: ``all,my.toml`` is every bundled scenario and my file."""
    from harness.runner import scenario_names

    items = [s.strip() for s in spec.split(",") if s.strip()]
    out: list[str] = []
    for s in items:
        out.extend(scenario_names() if s == "all" else [s])
    return out


def placed_scenarios(scenario: str, layouts: str, notice=None) -> list[str]:
    """``--scenario`` templates x ``--layouts SPLIT:A:B`` as ``TEMPLATE@SPLIT:INDEX`` scenario names:
    each template on every layout of A..B-1 it places on, each layout once (``notice`` is told how
    many it skips); a template that places on none of them is an error."""
    from scenarios.procedural import SPLIT_SIZE, SPLITS, placeable
    from scenarios.templates import TEMPLATES

    parts = layouts.split(":")
    if len(parts) != 3 or parts[0] not in SPLITS or not (parts[1].isdigit() and parts[2].isdigit()):
        raise ValueError(
            f"--layouts {layouts!r}: expected SPLIT:A:B with SPLIT one of {', '.join(SPLITS)}, e.g. test:0:50"
        )
    a, b = int(parts[1]), int(parts[2])
    if b <= a:
        raise ValueError(f"--layouts {layouts!r} selects no layout")
    if b > SPLIT_SIZE:
        raise ValueError(f"--layouts {layouts!r}: a split has layouts 0 .. {SPLIT_SIZE - 1}, "
                         f"so B is at most {SPLIT_SIZE}")
    names = list(TEMPLATES) if scenario == "all" else [s.strip() for s in scenario.split(",") if s.strip()]
    bad = [s for s in names if s not in TEMPLATES]
    if bad:
        raise ValueError(f"--layouts runs templates; {bad} are not (valid: {', '.join(TEMPLATES)})")
    progress = None
    if notice is not None and b - a > 25:
        notice(f"placing {len(names)} template(s) on {b - a} layouts (about {0.05 + 0.04 * len(names):.2f} s each)")
        progress = lambda done, total: notice(f"placement: {done} of {total} layouts tried")  # noqa: E731
    fits = placeable(names, parts[0], a, b, progress=progress)
    out = []
    for t in names:
        if not fits[t]:
            raise ValueError(f"--layouts {layouts!r}: template {t!r} places on none of these layouts")
        if notice is not None and len(fits[t]) < b - a:
            notice(f"{t}: {len(fits[t])} of the {b - a} layouts {layouts} (the others cannot host it)")
        out.extend(f"{t}@{parts[0]}:{k}" for k in fits[t])
    return out


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        return _main(args)
    except KeyboardInterrupt:  # outside the episodes (set-up, placement, tables, figures): nothing half-written
        if _has_records(args.out):
            print(f"evaluate.py: interrupted; the episodes recorded in {args.out}/records.jsonl are kept: run the "
                  "same command again to resume", file=sys.stderr)
        else:  # (a trial: Ctrl-C during set-up said records were kept in a folder never made)
            print(f"evaluate.py: interrupted before any episode was recorded: nothing recorded in {args.out}; run "
                  "the same command again to start", file=sys.stderr)
        return 130


def _has_records(out: str) -> bool:
    """Whether ``out/records.jsonl`` holds a usable record (a file that cannot be read holds none)."""
    from harness.runner import load_records

    try:
        return bool(load_records(out))
    except (ValueError, OSError):
        return False


def _main(args: Args) -> int:
    if args.workers < 0:
        print(f"evaluate.py: error: --workers must be >= 0 (0: one per core), got {args.workers}", file=sys.stderr)
        return 2
    from harness.backends import make_backend
    from harness.report import write_figures, write_tables
    from harness.runner import SweepInterrupted, run_sweep

    def notice(msg: str) -> None:
        print(f"evaluate.py: {msg}", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    ran: list[dict] = []
    backend = None
    try:
        scenarios = placed_scenarios(args.scenario, args.layouts, notice) if args.layouts else _scenarios(args.scenario)
        backend = make_backend(args.backend, workers=args.workers or None, address=args.address)
        records = run_sweep(
            [p.strip() for p in args.policy.split(",") if p.strip()],
            scenarios,
            args.seeds,
            args.out,
            workers=args.workers or None,
            trace=args.trace,
            progress=not args.quiet,
            on_record=ran.append,
            notice=notice,
            backend=backend,
        )
    except (ValueError, FileNotFoundError) as e:
        print(f"evaluate.py: error: {e}", file=sys.stderr)
        return 2
    except SweepInterrupted as e:
        print(f"evaluate.py: {e}", file=sys.stderr)
        return 143 if e.signame == "SIGTERM" else 130  # 128 + the signal's number, as the shell reports it
    finally:
        if backend is not None:
            backend.close()
    wall = time.perf_counter() - t0
    rows = write_tables(records, args.out)
    no_traces = not any(r.get("trace") for r in records)
    if not args.no_figures and no_traces:
        how = ("--trace first draws them" if args.trace == "none" else
               f"they were recorded without one, and a resumed sweep does not run them again: --trace {args.trace} "
               "into a new --out folder draws them")
        print(f"no figures: no episode in {args.out} kept a trace; {how}", file=sys.stderr)
    elif not args.no_figures:
        write_figures(records, args.out)
    errors = [r for r in records if "error" in r]
    print(open(f"{args.out}/summary.md").read())
    earlier = f", {len(records) - len(ran)} already recorded in {args.out}" if len(records) > len(ran) else ""
    print(
        f"{len(records)} episodes ({len(errors)} errors): {len(ran)} run in {wall:.1f} s{earlier}; "
        f"records in {args.out}/records.jsonl"
    )
    for r in errors[:5]:
        print(f"  error: {r['policy']} {r['scenario']} seed {r['seed']}: {r['error']}", file=sys.stderr)
    return 1 if errors or not rows else 0


if __name__ == "__main__":
    sys.exit(main())
