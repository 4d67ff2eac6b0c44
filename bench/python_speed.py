"""The Python API's speed against the Rust closed loop (issue 22's targets), one process.

    FORCETRACK_BIN=target/release/forcetrack python bench/python_speed.py [--duration 2] [--envs 8]

Prints control periods per second of:
1. the Rust closed loop: ``forcetrack bench --json`` (physics steps/s ÷ steps per period; the
   CLI's loop streams into the on-line metrics) and, in this process, one ``sim.step(P)``
   call over the whole run (the Rust loop with no Python between periods);
2. a Python loop of ``sim.step()`` reading ``sim.data["f_n"]`` each period (target: ≥ 60 % of
   the Rust loop);
3. ``VecSim`` with 1 and 2 threads, ``step()`` per period (target: 2 threads ≥ 1.8× one);
4. ``sim.reset()`` (target: ≤ 1 ms) and, for scale, ``Model.from_file`` (the parse, IK and
   checks a reset does not redo).
Best of ``--repeat`` runs each (the machine's other load only slows a run down); the VecSim
runs interleave 1 and 2 threads.
"""

import argparse
import json
import os
import pathlib
import subprocess
import time

import forcetrack

ROOT = pathlib.Path(__file__).resolve().parents[1]


def best(repeat, f):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default=str(ROOT / "assets/scenarios/fig06.toml"))
    p.add_argument("--duration", type=float, default=2.0)
    p.add_argument("--envs", type=int, default=8)
    p.add_argument("--repeat", type=int, default=5)
    a = p.parse_args()

    model = forcetrack.Model.from_file(a.scenario, duration=a.duration)
    periods = model.periods
    per_tick = round(model.control_period / model.physics_dt)
    print(f"{model.name}: {a.duration} s, {periods} control periods ({per_tick} physics steps each)")

    binary = os.environ.get("FORCETRACK_BIN", str(ROOT / "target/release/forcetrack"))
    cli = None
    if pathlib.Path(binary).exists():
        out = subprocess.run([binary, "bench", a.scenario, "--duration", str(a.duration), "--json"],
                             capture_output=True, text=True, check=True).stdout
        report = json.loads(out)
        steps_per_s = report.get("steps_per_second") or report.get("steps_per_s")
        if steps_per_s:
            cli = steps_per_s / per_tick
            print(f"rust (forcetrack bench):        {cli:10.0f} periods/s")
        else:
            print(f"rust (forcetrack bench): keys {sorted(report)}")

    sim = forcetrack.Sim(model)

    def whole():
        sim.reset()
        sim.step(periods)

    rust = periods / best(a.repeat, whole)
    print(f"rust (one sim.step({periods})):     {rust:10.0f} periods/s")

    def loop():
        sim.reset()
        f = sim.data["f_n"]
        total = 0.0
        for _ in range(periods):
            sim.step()
            total += float(f)

    py = periods / best(a.repeat, loop)
    print(f"python loop of sim.step():      {py:10.0f} periods/s  = {py / rust:.0%} of one call"
          + (f", {py / cli:.0%} of forcetrack bench" if cli else "") + "  (target ≥ 60 %)")

    # 1 and 2 threads interleaved, best of each: this VM's second core comes and goes.
    sims = {t: forcetrack.VecSim(model, a.envs, t) for t in (1, 2)}
    per_call = {1: [], 2: []}
    one_call = {1: [], 2: []}
    for _ in range(a.repeat):
        for t, vs in sims.items():
            vs.reset()
            start = time.perf_counter()
            for _ in range(periods):
                vs.step()
            per_call[t].append(time.perf_counter() - start)
            vs.reset()
            start = time.perf_counter()
            vs.step(periods)
            one_call[t].append(time.perf_counter() - start)
    for t in (1, 2):
        rate = a.envs * periods / min(per_call[t])
        print(f"VecSim({a.envs} envs, {t} thread{'s' if t > 1 else ' '}):      {rate:10.0f} env-periods/s")
    ratio = min(per_call[1]) / min(per_call[2])
    print(f"VecSim 2 threads / 1 thread:    {ratio:10.2f}×  step() per period (target ≥ 1.8×, {os.cpu_count()} cores)")
    ratio = min(one_call[1]) / min(one_call[2])
    print(f"                                {ratio:10.2f}×  one step({periods}) call")

    n = 1000
    sim.reset()
    sim.step(10)
    reset = best(a.repeat, lambda: [sim.reset() for _ in range(n)]) / n
    print(f"sim.reset():                    {reset * 1e6:10.1f} µs  (target ≤ 1 ms)")
    noisy = best(a.repeat, lambda: [sim.reset(seed=s) for s in range(n)]) / n
    print(f"sim.reset(seed=s):              {noisy * 1e6:10.1f} µs")
    load = best(a.repeat, lambda: forcetrack.Model.from_file(a.scenario, duration=a.duration))
    print(f"Model.from_file (for scale):    {load * 1e3:10.1f} ms")


if __name__ == "__main__":
    main()
