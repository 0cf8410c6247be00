"""Data-collection throughput of every environment: ``python -m actlib.envs.bench [--n 50000]``.

For each environment it prints the transitions per second of :func:`actlib.envs.collect` (median
of ``--repeats`` runs after one warm-up, uniform policy, default episode length) and of a plain
single-environment ``step()`` loop for comparison. Figures, not assertions; tests never time
anything. Minigrid environments include their per-episode layout generation; the toy DBN domains
(``dbn_*``) are included.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np

from actlib.envs.collect import collect
from actlib.envs.registry import ALL_ENV_NAMES, make


def bench_collect(name: str, n: int, repeats: int) -> float:
    collect(name, min(n, 2_000), seed=0)  # warm-up: tile caches, imports
    times = []
    for r in range(repeats):
        start = time.perf_counter()
        collect(name, n, seed=r)
        times.append(time.perf_counter() - start)
    return n / statistics.median(times)


def bench_step(name: str, steps: int) -> float:
    env = make(name)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, env.action_space.n, steps)
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(int(a))
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=50_000, help="transitions per collect() run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--steps", type=int, default=2_000, help="single-env step() calls")
    parser.add_argument("--envs", nargs="*", default=list(ALL_ENV_NAMES),
                        choices=ALL_ENV_NAMES)
    args = parser.parse_args(argv)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"numpy {np.__version__}")
    print(f"{'env':<20} {'obs shape':<14} {'collect (steps/s)':>18} {'env.step (steps/s)':>19}")
    results = {}
    for name in args.envs:
        shape = make(name).observation_space.shape
        fast = bench_collect(name, args.n, args.repeats)
        slow = bench_step(name, args.steps)
        results[name] = {"collect_steps_per_s": fast, "step_steps_per_s": slow}
        print(f"{name:<20} {str(shape):<14} {fast:>18,.0f} {slow:>19,.0f}")
    return results


if __name__ == "__main__":
    main()
