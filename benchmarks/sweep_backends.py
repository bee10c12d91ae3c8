"""Episodes per second per core: the local process pool against Ray, on this machine.

    python benchmarks/sweep_backends.py                        # stack,blind x all scenarios x seeds 0:3, 2 workers
    python benchmarks/sweep_backends.py --seeds 0:6 --workers 2

Runs the same sweep (no traces, fresh output folders) on the local backend (``--workers``
processes) and on the Ray backend (a local Ray instance with ``--workers`` CPUs, 127.0.0.1), and
prints for each: the wall time of the episodes, episodes per second and per second per core; for
Ray also the time to start the instance (paid once per sweep, not per episode). The overhead ratio
is local episodes/s over Ray episodes/s (both without Ray's start). It checks that both backends
gave the same outcomes (records less their timings).
"""

from __future__ import annotations

import argparse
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
    a = ap.parse_args()
    policies = a.policy.split(",")
    results = {}
    for name in ("local", "ray"):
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
        results[name] = (recs, wall)
        eps = n / wall
        extra = f", Ray start {start_s:.1f} s" if name == "ray" else ""
        print(
            f"{name:5s}: {n} episodes ({len(errors)} errors) in {wall:.1f} s on {a.workers} cores: "
            f"{eps:.2f} episodes/s, {eps / a.workers:.3f} per core{extra}"
        )
    (lr, lw), (rr, rw) = results["local"], results["ray"]
    key = lambda r: (r["policy"], r["scenario"], r["seed"])  # noqa: E731
    same = {key(r): _outcome(r) for r in lr} == {key(r): _outcome(r) for r in rr}
    print(f"overhead ratio (local episodes/s / Ray episodes/s): {(len(lr) / lw) / (len(rr) / rw):.2f}")
    print(f"outcomes identical: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
