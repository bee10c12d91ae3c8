"""Episodes per second per core: the local process pool against Ray, on this machine.

    python benchmarks/sweep_backends.py                        # stack,blind x all scenarios x seeds 0:3, 2 workers
    python benchmarks/sweep_backends.py --seeds 0:6 --workers 2
    python benchmarks/sweep_backends.py --repeats 2            # local, ray, ray, local: a drifting load cancels

Runs the same sweep (no traces, fresh output folders) on the local backend (``--workers``
processes) and on the Ray backend (a local Ray instance with ``--workers`` CPUs, 127.0.0.1), and
prints for each run: the wall time of the episodes, episodes per second and per second per core,
and the machine's 1-minute load average before and after (on a shared machine the other jobs'
load moves the figures more than Ray does); for Ray also the time to start the instance (paid
once per sweep, not per episode). With ``--repeats N`` the backends alternate (local, ray, ray,
local, ...) and the means are compared. The overhead ratio is local episodes/s over Ray episodes/s
(both without Ray's start). It checks that every run gave the same outcomes (records less their
timings).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.backends import LocalBackend, RayBackend  # noqa: E402
from harness.runner import run_sweep  # noqa: E402


def _outcome(rec: dict) -> dict:
    return {k: v for k, v in rec.items() if k != "wall_s" and "_ms_" not in k}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default="stack,blind")
    ap.add_argument("--scenario", default="all")
    ap.add_argument("--seeds", default="0:3")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1, help="runs per backend, alternating (ABBA...)")
    a = ap.parse_args()
    policies = a.policy.split(",")
    order = [("local", "ray") if i % 2 == 0 else ("ray", "local") for i in range(a.repeats)]
    rates: dict[str, list[float]] = {"local": [], "ray": []}
    outcomes = []
    for name in (n for pair in order for n in pair):
        load0 = os.getloadavg()[0]
        backend = LocalBackend(a.workers) if name == "local" else RayBackend(workers=a.workers)
        start_s = 0.0
        if name == "ray":
            t0 = time.perf_counter()
            backend.start()
            start_s = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            recs = run_sweep(policies, a.scenario, a.seeds, out, trace="none", progress=False, backend=backend)
            wall = time.perf_counter() - t0
        backend.close()
        n = len(recs)
        errors = [r for r in recs if "error" in r]
        key = lambda r: (r["policy"], r["scenario"], r["seed"])  # noqa: E731
        outcomes.append({key(r): _outcome(r) for r in recs})
        eps = n / wall
        rates[name].append(eps)
        extra = f", Ray start {start_s:.1f} s" if name == "ray" else ""
        print(
            f"{name:5s}: {n} episodes ({len(errors)} errors) in {wall:.1f} s on {a.workers} cores: "
            f"{eps:.2f} episodes/s, {eps / a.workers:.3f} per core{extra}; "
            f"load {load0:.2f} -> {os.getloadavg()[0]:.2f}",
            flush=True,
        )
    local, ray = statistics.mean(rates["local"]), statistics.mean(rates["ray"])
    same = all(o == outcomes[0] for o in outcomes)
    if a.repeats > 1:
        print(f"means: local {local:.2f} episodes/s ({local / a.workers:.3f} per core), "
              f"ray {ray:.2f} ({ray / a.workers:.3f} per core)")  # fmt: skip
    print(f"overhead ratio (local episodes/s / Ray episodes/s): {local / ray:.2f}")
    print(f"outcomes identical: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
