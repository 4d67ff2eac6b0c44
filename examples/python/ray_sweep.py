"""A 2x2 sweep of fig10 (k_f x f_d) on a local Ray: one Ray task per point.

    pip install ./python "ray>=2.59"
    RAY_AUTH_MODE=disabled python examples/python/ray_sweep.py

Each task receives the point's scenario as TOML text (Rust objects don't pickle) and returns
its row; the rows are the ones `forcetrack sweep assets/sweeps/fig10_gains.toml` computes.
On a cluster, `ray.init(address="auto")` instead, with the repository checked out at the
same path on every node (the scenario's relative paths resolve there).
"""

import argparse
import os
import pathlib
import time

import ray

import forcetrack

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="seconds of each run")
    parser.add_argument("--cpus", type=int, default=2, help="CPUs of the local Ray")
    parser.add_argument(
        "--sweep",
        default=str(ROOT / "assets" / "sweeps" / "fig10_gains.toml"),
        help="the sweep file (default: the 2x2 fig10_gains.toml)",
    )
    args = parser.parse_args()
    # A local cluster, offline: no dashboard; token auth (on since Ray 2.59) off unless set.
    os.environ.setdefault("RAY_AUTH_MODE", "disabled")
    ray.init(num_cpus=args.cpus, include_dashboard=False, log_to_driver=False)
    try:
        start = time.perf_counter()
        result = forcetrack.sweep(
            args.sweep,
            duration=args.duration,
            executor="ray",
        )
        elapsed = time.perf_counter() - start
    finally:
        ray.shutdown()
    print(forcetrack.sweep_table(result))
    print(f"{len(result['rows'])} points on Ray ({args.cpus} CPUs) in {elapsed:.1f} s")
    assert len(result["rows"]) == result["points_total"], result["rows"]


if __name__ == "__main__":
    main()
