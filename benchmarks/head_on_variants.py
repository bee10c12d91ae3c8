"""The head-on AGV of issue 14 on variants of its test: how often the stack gets out of the way.

An AGV drives south along the cart's line in the default house's 4 m west headland and never turns
away (tests/planners/test_stack_safety.py, the variant at 0.5 m/s from y = 12 m on the line). Here its
speed, start and lateral offset vary; each variant is one episode of the stack (seed 0). Printed per
variant: reached the goal, contact (and of which type), least footprint gap to the AGV, failure types;
then the counts. The stack with ``--no-give-way`` (StackConfig.give_way = False) is the comparison.

    .venv/bin/python benchmarks/head_on_variants.py [--workers 2] [--no-give-way]
"""

from __future__ import annotations

import argparse
import itertools
import re
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

#: the test's scenario file; each variant rewrites its AGV's route and speed
SCENARIO = Path(__file__).resolve().parents[1] / "tests" / "planners" / "data" / "head_on.toml"

SPEEDS = (0.3, 0.5, 0.7, 1.0)
STARTS = (9.0, 11.0, 13.0)
OFFSETS = (-0.15, 0.0, 0.15)


def episode(args: tuple[float, float, float, bool, str]) -> tuple:
    """One variant's record (in a worker process)."""
    from harness import runner
    from planners.stack import PaperStack, StackConfig

    v, y0, dx, give_way, folder = args
    text, n_route = re.subn(r"route = \[\[2\.2, 12\.0\], \[2\.2, 0\.6\]\]",
                            f"route = [[{2.2 + dx}, {y0}], [{2.2 + dx}, 0.6]]", SCENARIO.read_text())
    text, n_speed = re.subn(r"speed_mps = 0\.5", f"speed_mps = {v}", text)
    if (n_route, n_speed) != (1, 1):
        raise RuntimeError(f"{SCENARIO} no longer has the AGV's route and speed this script varies")
    f = Path(folder) / f"head-on_{v}_{y0}_{dx}.toml"
    f.write_text(text)
    if not give_way:  # the comparison: the harness' stack with the manoeuvre switched off
        runner.make_policy = lambda spec: PaperStack(StackConfig(give_way=False))
    rec, _ = runner.run_episode(runner.Job("stack", str(f), 0))
    return args[:3], rec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-give-way", action="store_true", help="the stack with StackConfig.give_way = False")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        jobs = [(v, y0, dx, not args.no_give_way, folder) for v, y0, dx in itertools.product(SPEEDS, STARTS, OFFSETS)]
        print("| AGV m/s | start y m | offset m | goal | contact | min gap AGV m | failure types |")
        print("| --- | --- | --- | --- | --- | --- | --- |")
        n_goal = n_clear = n_half = 0
        with ProcessPoolExecutor(args.workers) as ex:
            for (v, y0, dx), rec in ex.map(episode, jobs):
                gap = rec["min_gap_agv_m"]
                clear = not rec["collision"]
                n_goal += bool(rec["success"]) and clear
                n_clear += clear
                n_half += clear and gap is not None and gap >= 0.5
                print(f"| {v} | {y0} | {dx:+.2f} | {'yes' if rec['success'] else 'no'} | "
                      f"{'no' if clear else 'yes'} | {'-' if gap is None else f'{gap:.3f}'} | "
                      f"{', '.join(rec['failure_types']) or '-'} |", flush=True)
    print(f"\n{len(jobs)} variants ({'without' if args.no_give_way else 'with'} the give-way manoeuvre): "
          f"no contact {n_clear}, of them >= 0.5 m from the AGV {n_half}; goal reached with no contact {n_goal}")


if __name__ == "__main__":
    main()
