"""Env throughput: control steps per second and reset time, and resident memory over a long run;
then the same env 16 times over: gymnasium's SyncVectorEnv against the native vector env.

Setting (issue 2): no rendering, random actions, the default 64-beam lidar, three moving actors.
Targets: >= 5,000 control steps per second in one process; one env adds <= ~30 MB, and neither
100,000 steps nor 1,000 resets make the process grow (issue 2); reset <= 1 ms median, and the
native vector env (``greenspray_env.vector``, 16 envs, one process) >= 4x the aggregate steps/s of
SyncVectorEnv over the same 16 envs (issue 17). Times are wall clock and, beside them, this
process's CPU time (``time.process_time``): on a machine other jobs share, the CPU time says what
the code costs and the wall clock what it got. Also 200,000 steps with 2,000 resets
when the garbage collector is left alone (resets leave no reference cycles, issue 15).

    .venv/bin/python benchmarks/env_throughput.py [--steps 100000] [--resets 1000] [--vec-steps 2000]
    .venv/bin/python benchmarks/env_throughput.py --soak-only [--soak-steps 200000] [--soak-resets 2000]
"""

from __future__ import annotations

import argparse
import gc
import os
import resource
import statistics
import time

import numpy as np


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def env_kwargs() -> dict:
    from greenspray_env import ActorEvent, ActorSpec

    actors = (
        ActorSpec("person", ((12.0, 0.3), (12.0, 1.3), (12.5, 1.3), (12.5, 0.3)), 0.8, name="crosser"),
        ActorSpec("person", ((1.0, 2.0), (1.0, 12.0)), 1.0, name="headland walker"),
        ActorSpec("agv", ((27.0, 0.8), (5.0, 0.8)), 0.6, events=(ActorEvent(8.0, "stop"), ActorEvent(10.0, "go"))),
    )
    return {"actors": actors, "sim": {"terminate_on_contact": False}}


def make_env():
    import gymnasium as gym

    import greenspray_env  # noqa: F401

    return gym.make("GreenSpray/Greenhouse-v0", **env_kwargs())


def vector_rate(venv, n_envs: int, steps: int) -> tuple[float, float]:
    """Aggregate control steps/s over ``steps`` vector steps (wall clock, CPU time)."""
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (256, n_envs, 2)).astype(np.float32)
    actions[..., 0] = np.abs(actions[..., 0])  # keep moving
    for k in range(50):  # warm-up
        venv.step(actions[k % 256])
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(steps):
        venv.step(actions[k % 256])
    return steps * n_envs / (time.perf_counter() - t0), steps * n_envs / (time.process_time() - c0)


def soak(steps: int, resets: int, samples: list[tuple[int, float]] | None = None) -> tuple[float, float, int]:
    """RSS before and after ``steps`` steps with ``resets`` resets spread over them, leaving the garbage
    collector alone (issue 15), and how many objects its automatic passes found in reference cycles.
    ``samples``, if given, receives (step, RSS in MB) at ten points of the run (is it flat, or rising?)."""
    env = make_env()
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (4096, 2)).astype(np.float32)
    for i in range(2000):  # warm-up, as above
        if i % 100 == 0:
            env.reset(seed=i)
        env.step(actions[i % 4096])
    found = []

    def count(phase, info):
        if phase == "stop":
            found.append(info["collected"])

    every = max(1, steps // max(1, resets))
    gc.collect()  # what the set-up left; from here on the collector is left alone
    gc.callbacks.append(count)
    try:
        before = rss_mb()
        sample_every = max(1, steps // 10)
        for i in range(steps):
            if i % every == 0:
                env.reset(seed=i)
            env.step(actions[i % 4096])
            if samples is not None and (i + 1) % sample_every == 0:
                samples.append((i + 1, rss_mb()))
        after = rss_mb()
    finally:
        gc.callbacks.remove(count)
    return before, after, sum(found)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=100_000, help="control steps to time")
    ap.add_argument("--resets", type=int, default=1000, help="resets to time")
    ap.add_argument("--vec-steps", type=int, default=2000, help="vector steps of the native vector env to time")
    ap.add_argument("--num-envs", type=int, default=16, help="envs of the vector envs")
    ap.add_argument("--soak-steps", type=int, default=200_000, help="steps of the run without forcing the GC")
    ap.add_argument("--soak-resets", type=int, default=2000, help="resets spread over that run")
    ap.add_argument("--soak-only", action="store_true", help="only the run without forcing the GC (issue 15)")
    args = ap.parse_args()
    if args.soak_only:
        main_soak(args.soak_steps, args.soak_resets)
        return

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
    t0, c0 = time.perf_counter(), time.process_time()
    episodes = 0
    for i in range(args.steps):
        _, _, term, trunc, _ = env.step(actions[i % 4096])
        if term or trunc:
            env.reset()
            episodes += 1
    dt = time.perf_counter() - t0
    cpu_dt = time.process_time() - c0
    rss_steps = rss_mb()
    reset_wall, reset_cpu = [], []
    for i in range(args.resets):
        t0, c0 = time.perf_counter(), time.process_time()
        env.reset(seed=i)
        reset_wall.append(time.perf_counter() - t0)
        reset_cpu.append(time.process_time() - c0)
    reset_s = statistics.median(reset_wall)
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
    print(f"load average         : {os.getloadavg()[0]:10.2f}   ({os.cpu_count()} cores)")
    print(f"control steps/s      : {sps:10.0f}   (target >= 5000: {'PASS' if sps >= 5000 else 'FAIL'}, ratio {sps / 5000:.2f}; "
          f"CPU time: {args.steps / cpu_dt:.0f})")
    print(f"time per step        : {dt / args.steps * 1e6:10.1f} us  ({episodes} episodes ended inside the run)")
    print(f"reset median         : {reset_s * 1e3:10.2f} ms   (target <= 1 ms: {'PASS' if reset_s <= 1e-3 else 'FAIL'}; "
          f"CPU time {statistics.median(reset_cpu) * 1e3:.2f} ms; mean {statistics.mean(reset_wall) * 1e3:.2f} ms)")
    print(f"RSS library + kernels: {base - before_import:10.1f} MB   (import greenspray_env and the first env's JIT load, once per process)")
    print(f"RSS before env       : {base:10.1f} MB")
    print(f"RSS one env added    : {after_make - base:10.1f} MB   (target <= 30 MB)")
    print(f"RSS {args.steps} steps   : {rss_start:7.1f} -> {rss_steps:7.1f} MB  (growth {rss_steps - rss_start:+.1f} MB)")
    print(f"RSS {args.resets} resets     : {rss_steps:7.1f} -> {rss_end:7.1f} MB  (growth {rss_end - rss_steps:+.1f} MB)")
    print(f"RSS after 4 more blocks of {args.resets} resets + {args.steps // 10} steps: "
          + " -> ".join(f"{b:.1f}" for b in blocks) + f" MB (first to last block: {blocks[-1] - blocks[0]:+.1f} MB)")
    s0, s1, cyc = soak(args.soak_steps, args.soak_resets)
    print(f"RSS {args.soak_steps} steps + {args.soak_resets} resets, GC left alone: {s0:7.1f} -> {s1:7.1f} MB  "
          f"(growth {s1 - s0:+.1f} MB; objects the automatic GC found in cycles: {cyc})")

    import gymnasium as gym

    from greenspray_env.vector import GreenhouseVectorEnv

    n = args.num_envs
    sync = gym.vector.SyncVectorEnv([make_env for _ in range(n)])
    native = GreenhouseVectorEnv(n, max_episode_steps=1000, **env_kwargs())
    # the SyncVectorEnv is timed over fewer vector steps (it is the slow one); both see the same actions
    sync_wall, sync_cpu = vector_rate(sync, n, max(50, args.vec_steps // 5))
    nat_wall, nat_cpu = vector_rate(native, n, args.vec_steps)
    counts = native.step_counts
    ratio, ratio_cpu = nat_wall / sync_wall, nat_cpu / sync_cpu
    print(f"SyncVectorEnv N={n}  : {sync_wall:10.0f} steps/s aggregate  ({sync_wall / sps:.2f}x one env; CPU time {sync_cpu:.0f})")
    print(f"native vector N={n}  : {nat_wall:10.0f} steps/s aggregate  ({nat_wall / sps:.2f}x one env; CPU time {nat_cpu:.0f}; "
          f"{counts['coasted']} of {sum(counts.values())} sub-env steps without pymunk)")
    print(f"native / Sync        : {ratio:10.2f}x   (target >= 4: {'PASS' if ratio >= 4 else 'FAIL'}; CPU time {ratio_cpu:.2f}x)")
    print(f"load average after   : {os.getloadavg()[0]:10.2f}")


def main_soak(steps: int, resets: int) -> None:
    """``--soak-only``: the soak alone, with its RSS along the way, its time and the load."""
    load0, t0, c0 = os.getloadavg()[0], time.perf_counter(), time.process_time()
    samples: list[tuple[int, float]] = []
    s0, s1, cyc = soak(steps, resets, samples)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f"load average         : {load0:10.2f} -> {os.getloadavg()[0]:.2f}   ({os.cpu_count()} cores)")
    print(f"soak                 : {steps} steps, {resets} resets, GC left alone, {wall:.1f} s (CPU time {cpu:.1f} s)")
    print(
        f"RSS                  : {s0:7.1f} -> {s1:7.1f} MB  (growth {s1 - s0:+.1f} MB; "
        f"objects the automatic GC found in cycles: {cyc})"
    )
    print("RSS along the run    : " + ", ".join(f"{k:,} {mb:.1f}" for k, mb in samples) + " MB (step, RSS)")


if __name__ == "__main__":
    main()
