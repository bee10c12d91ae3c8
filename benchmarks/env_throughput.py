"""Env throughput: control steps per second and reset time, and resident memory over a long run.

Setting (issue 2): no rendering, random actions, the default 64-beam lidar, three moving actors.
Target: >= 5,000 control steps per second in one process; one env adds <= ~30 MB, and neither
100,000 steps nor 1,000 resets make the process grow.

    .venv/bin/python benchmarks/env_throughput.py [--steps 100000] [--resets 1000]
"""

from __future__ import annotations

import argparse
import gc
import resource
import time

import numpy as np


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def make_env():
    import gymnasium as gym

    import greenspray_env  # noqa: F401
    from greenspray_env import ActorEvent, ActorSpec

    actors = (
        ActorSpec("person", ((12.0, 0.3), (12.0, 1.3), (12.5, 1.3), (12.5, 0.3)), 0.8, name="crosser"),
        ActorSpec("person", ((1.0, 2.0), (1.0, 12.0)), 1.0, name="headland walker"),
        ActorSpec("agv", ((27.0, 0.8), (5.0, 0.8)), 0.6, events=(ActorEvent(8.0, "stop"), ActorEvent(10.0, "go"))),
    )
    return gym.make("GreenSpray/Greenhouse-v0", actors=actors, sim={"terminate_on_contact": False})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=100_000, help="control steps to time")
    ap.add_argument("--resets", type=int, default=1000, help="resets to time")
    args = ap.parse_args()

    import gymnasium  # noqa: F401  (import cost outside the measurement)
    import pymunk  # noqa: F401

    gc.collect()
    before_import = rss_mb()
    import greenspray_env  # noqa: F401  (numba + llvmlite, once per process)

    warm = make_env()  # the first env loads the compiled kernels, once per process
    warm.reset(seed=0)
    warm.close()
    gc.collect()
    base = rss_mb()
    env = make_env()
    env.reset(seed=0)
    after_make = rss_mb()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (4096, 2)).astype(np.float32)
    actions[:, 0] = np.abs(actions[:, 0])  # keep moving
    for i in range(1000):  # warm-up
        env.step(actions[i % 4096])
    rss_start = rss_mb()
    t0 = time.perf_counter()
    episodes = 0
    for i in range(args.steps):
        _, _, term, trunc, _ = env.step(actions[i % 4096])
        if term or trunc:
            env.reset()
            episodes += 1
    dt = time.perf_counter() - t0
    rss_steps = rss_mb()
    t0 = time.perf_counter()
    for i in range(args.resets):
        env.reset(seed=i)
    reset_s = (time.perf_counter() - t0) / args.resets
    gc.collect()
    rss_end = rss_mb()
    # growth or plateau? the allocator's high-water mark rises over the first thousand or so
    # resets and then stays; a leak keeps rising. Four more blocks of resets and steps tell.
    blocks = []
    for _ in range(4):
        for i in range(args.resets):
            env.reset(seed=i)
        for i in range(args.steps // 10):
            _, _, term, trunc, _ = env.step(actions[i % 4096])
            if term or trunc:
                env.reset()
        gc.collect()
        blocks.append(rss_mb())
    sps = args.steps / dt
    print(f"control steps/s      : {sps:10.0f}   (target >= 5000: {'PASS' if sps >= 5000 else 'FAIL'}, ratio {sps / 5000:.2f})")
    print(f"time per step        : {dt / args.steps * 1e6:10.1f} us  ({episodes} episodes ended inside the run)")
    print(f"reset                : {reset_s * 1e3:10.2f} ms")
    print(f"RSS library + kernels: {base - before_import:10.1f} MB   (import greenspray_env and the first env's JIT load, once per process)")
    print(f"RSS before env       : {base:10.1f} MB")
    print(f"RSS one env added    : {after_make - base:10.1f} MB   (target <= 30 MB)")
    print(f"RSS {args.steps} steps   : {rss_start:7.1f} -> {rss_steps:7.1f} MB  (growth {rss_steps - rss_start:+.1f} MB)")
    print(f"RSS {args.resets} resets     : {rss_steps:7.1f} -> {rss_end:7.1f} MB  (growth {rss_end - rss_steps:+.1f} MB)")
    print(f"RSS after 4 more blocks of {args.resets} resets + {args.steps // 10} steps: "
          + " -> ".join(f"{b:.1f}" for b in blocks) + f" MB (first to last block: {blocks[-1] - blocks[0]:+.1f} MB)")


if __name__ == "__main__":
    main()
