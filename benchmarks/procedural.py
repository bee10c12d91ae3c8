"""Procedural greenhouses: layouts generated + validated per second, env reset on a generated layout.

    python benchmarks/procedural.py                 # figures against the target
    python benchmarks/procedural.py --sheet docs/figures/procedural_contact_sheet.png

Target (issue 12): generation + validation <= 50 ms median for a 32 m x 15 m house.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace

from greenspray_env.procedural import LayoutSpec, generate_layout


def contact_sheet(path: str, seeds=range(12)) -> str:
    """12 generated layouts (default spec) on one figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from greenspray_env.render import plot_layout

    fig, axes = plt.subplots(3, 4, figsize=(16, 12))
    for ax, seed in zip(axes.ravel(), seeds, strict=True):
        lay = generate_layout(seed)
        n_dead = sum(p.kind == "dead_end" for p in lay.places) > 0
        plot_layout(ax, lay, places=True, title=(
            f"seed {seed}: {lay.hall_length_m:.1f} x {lay.hall_width_m:.1f} m, {len(lay.beds)} beds along "
            f"{lay.beds_along}" + (", dead ends" if n_dead else "") + (", partition" if lay.walls else "")))
        ax.tick_params(labelsize=6)
    fig.suptitle("generate_layout(seed), default LayoutSpec: beds green, pillars grey, clutter brown, walls black, "
                 "depot blue; dashed: headland stretches, >: aisle entries, x: dead ends", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=60, help="layouts per figure")
    ap.add_argument("--sheet", default=None, help="also write the contact sheet of seeds 0-11 here")
    args = ap.parse_args(argv)
    generate_layout(0)  # compile / load the numba kernels
    spec32 = replace(LayoutSpec(), hall_length_m=(32.0, 32.0), hall_width_m=(14.0, 16.0))
    for label, spec in (("32 x 15 m house (hall_length_m 32, hall_width_m 14-16)", spec32), ("default spec", None)):
        times, cpu = [], []
        for seed in range(args.n):
            t, c = time.perf_counter(), time.process_time()
            generate_layout(seed, spec)
            times.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
        med = statistics.median(times)
        # CPU time of this process too: on a shared machine wall time counts the other processes' turns
        print(f"generate_layout + validation, {label}: median {1e3 * med:.1f} ms wall ({1e3 * statistics.median(cpu):.1f}"
              f" ms CPU), p90 {1e3 * sorted(times)[int(0.9 * len(times))]:.1f} ms wall, {len(times) / sum(times):.1f} "
              f"layouts/s wall ({len(cpu) / sum(cpu):.1f} per CPU-second)" + ("  (target <= 50 ms median)" if spec is spec32 else ""))
    import gymnasium as gym

    import greenspray_env  # noqa: F401

    env = gym.make("GreenSpray/ProceduralRoute-v0", split="test")
    env.reset(seed=0)
    times, cpu = [], []
    for seed in range(args.n):
        t, c = time.perf_counter(), time.process_time()
        env.reset(seed=seed, options={"layout_seed": 0})
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    print(f"env reset on a generated layout (fixed layout_seed, route template): median "
          f"{1e3 * statistics.median(times):.1f} ms wall ({1e3 * statistics.median(cpu):.1f} ms CPU)")
    times, cpu = [], []
    for seed in range(min(args.n, 20)):
        t, c = time.perf_counter(), time.process_time()
        env.reset(seed=seed)
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    print(f"env reset drawing a new layout each time (generation + template + reset): median "
          f"{1e3 * statistics.median(times):.1f} ms wall ({1e3 * statistics.median(cpu):.1f} ms CPU)")
    if args.sheet:
        print("contact sheet:", contact_sheet(args.sheet))


if __name__ == "__main__":
    main()
