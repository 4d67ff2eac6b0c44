"""The driver of tests/cluster/ray.sh: a 16-point sweep on a real two-node Ray cluster, the
worker node SIGKILLed mid-sweep, its rows compared with the local sweep's bit for bit.

    python tests/cluster/ray_sweep.py --address 127.0.0.1:6380 --worker-port 6390 --out DIR

1. the reference: ``forcetrack.sweep(..., out=DIR/local)`` on local threads;
2. the same sweep on the cluster (``executor="ray"``, ``address=...``, ``out=DIR/ray``);
   a watcher thread waits until a point runs on the worker node (a ``ray::_ray_point``
   process under the raylet listening on ``--worker-port``), then SIGKILLs that raylet and
   every process under it: the node is gone, Ray retries its tasks on the head;
3. the rows (``sweep.json``, ``sweep.csv`` and the returned dict) equal the reference's;
4. a resume of the finished output runs nothing and gives the same rows; a resume of an
   output cut to 5 rows runs the other 11 on the cluster and gives the same rows again. The
   resume overhead (the first resume's wall time) is printed.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import signal
import threading
import time

import ray

import forcetrack

ROOT = pathlib.Path(__file__).resolve().parents[2]

GRID = """scenario = "{scenario}"
metric = "max_force_error_motion_n"
[grid]
"task.desired_force" = [20.0, 30.0, 40.0, 50.0]
"controller.kf" = [500.0, 750.0, 1000.0, 1250.0]
"""


def cmdline(pid: int) -> list[str]:
    try:
        raw = pathlib.Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return []
    return raw.decode(errors="replace").split("\0")


def children() -> dict[int, list[int]]:
    """Every process's children, from /proc."""
    kids: dict[int, list[int]] = {}
    for entry in pathlib.Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        kids.setdefault(ppid, []).append(int(entry.name))
    return kids


def descendants(pid: int) -> list[int]:
    kids, out, todo = children(), [], [pid]
    while todo:
        p = todo.pop()
        for c in kids.get(p, []):
            out.append(c)
            todo.append(c)
    return out


def worker_raylet(port: int) -> int:
    for entry in pathlib.Path("/proc").iterdir():
        if entry.name.isdigit():
            args = cmdline(int(entry.name))
            if args and args[0].endswith("raylet") and f"--node_manager_port={port}" in args:
                return int(entry.name)
    raise SystemExit(f"no raylet with --node_manager_port={port}")


def kill_node_when_busy(port: int, report: dict) -> None:
    """SIGKILLs the worker node (its raylet and every process under it) once one of its
    workers runs a sweep point."""
    raylet = worker_raylet(port)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        procs = descendants(raylet)
        busy = [p for p in procs if cmdline(p)[:1] == ["ray::_ray_point"]]
        if busy:
            for p in [raylet, *procs]:
                try:
                    os.kill(p, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            report.update(raylet=raylet, busy=busy, killed=1 + len(procs), at=time.monotonic())
            return
        time.sleep(0.02)
    report["error"] = "no point ever ran on the worker node"


def same_outputs(a: pathlib.Path, b: pathlib.Path) -> None:
    for name in ("sweep.json", "sweep.csv"):
        if (a / name).read_bytes() != (b / name).read_bytes():
            raise SystemExit(f"{b / name} differs from {a / name}")


def cut_log(src: pathlib.Path, dst: pathlib.Path, rows: int) -> None:
    """A copy of src's rows.jsonl holding its header and first `rows` rows: a sweep killed
    after `rows` points."""
    dst.mkdir(parents=True)
    lines = (src / "rows.jsonl").read_bytes().splitlines(keepends=True)
    (dst / "rows.jsonl").write_bytes(b"".join(lines[: 1 + rows]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--address", required=True, help="the head, HOST:PORT")
    parser.add_argument("--worker-port", type=int, required=True, help="the worker's raylet port")
    parser.add_argument("--out", type=pathlib.Path, required=True, help="a fresh folder")
    parser.add_argument("--duration", type=float, default=3.0, help="seconds of each run")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    sweep_file = args.out / "grid16.toml"
    sweep_file.write_text(GRID.format(scenario=ROOT / "assets" / "scenarios" / "fig10.toml"))
    common = dict(duration=args.duration)

    local = forcetrack.sweep(sweep_file, out=args.out / "local", **common)
    assert len(local["rows"]) == 16, len(local["rows"])

    ray.init(address=args.address, log_to_driver=False)
    nodes = [n for n in ray.nodes() if n["Alive"]]
    print(f"   cluster: {len(nodes)} nodes at {sorted({n['NodeManagerAddress'] for n in nodes})}")
    assert len(nodes) == 2, nodes

    report: dict = {}
    watcher = threading.Thread(target=kill_node_when_busy, args=(args.worker_port, report))
    watcher.start()
    start = time.monotonic()
    on_ray = forcetrack.sweep(
        sweep_file, executor="ray", address=args.address, out=args.out / "ray", **common
    )
    elapsed = time.monotonic() - start
    watcher.join()
    if "error" in report:
        raise SystemExit(report["error"])
    print(
        f"   worker node SIGKILLed {report['at'] - start:.1f} s into the sweep "
        f"(raylet {report['raylet']} and {report['killed'] - 1} processes under it, "
        f"{len(report['busy'])} running a point); its tasks were retried on the head"
    )
    for _ in range(600):
        alive = sum(n["Alive"] for n in ray.nodes())
        if alive == 1:
            break
        time.sleep(0.1)
    assert alive == 1, f"{alive} nodes still alive 60 s after the kill"
    print(f"   Ray marks the worker node dead {time.monotonic() - report['at']:.1f} s after the kill")
    assert on_ray["rows"] == local["rows"], "rows differ from the local sweep"
    same_outputs(args.out / "local", args.out / "ray")
    print(f"   16 rows in {elapsed:.1f} s, identical to the local sweep (sweep.json, sweep.csv)")

    start = time.monotonic()
    again = forcetrack.sweep(
        sweep_file, executor="ray", out=args.out / "ray", resume=True, **common
    )
    overhead = time.monotonic() - start
    assert again["rows"] == local["rows"]
    same_outputs(args.out / "local", args.out / "ray")
    print(f"   resume of the finished sweep: nothing to run, {overhead:.3f} s")

    cut_log(args.out / "ray", args.out / "cut", 5)
    start = time.monotonic()
    resumed = forcetrack.sweep(
        sweep_file, executor="ray", out=args.out / "cut", resume=True, **common
    )
    print(f"   resume after 5 of 16 rows: 11 points on the cluster in {time.monotonic() - start:.1f} s")
    assert resumed["rows"] == local["rows"]
    same_outputs(args.out / "local", args.out / "cut")
    logged = [json.loads(line) for line in (args.out / "cut" / "rows.jsonl").open()]
    assert len(logged) == 17, len(logged)
    ray.shutdown()


if __name__ == "__main__":
    main()
