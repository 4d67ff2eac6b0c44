"""Parameter sweeps from Python: the same points and rows as ``forcetrack sweep``."""

from __future__ import annotations

import json
import os
import time
from typing import Any, Mapping, Optional, Sequence, Tuple, Union

from ._forcetrack import _sweep_assemble, _sweep_open, _sweep_plan, _sweep_point, _sweep_run

PathLike = Union[str, "os.PathLike[str]"]


def _ray_point(pending: str, text: str, scenario_path: str) -> Tuple[str, float]:
    """One point in a Ray worker: the point's scenario text in, its row's JSON and the
    seconds it took out (Rust objects don't pickle; text does)."""
    from ._forcetrack import _sweep_point as point

    start = time.perf_counter()
    row = point(pending, text, scenario_path)
    return row, time.perf_counter() - start


def sweep(
    path: PathLike,
    grid: Optional[Mapping[str, Sequence[Any]]] = None,
    *,
    metric: Optional[str] = None,
    duration: Optional[float] = None,
    executor: Optional[str] = None,
    jobs: int = 0,
    batch: int = 16,
    out: Optional[PathLike] = None,
    resume: bool = False,
    overwrite: bool = False,
    point_timeout: Optional[float] = None,
    address: Optional[str] = None,
    max_retries: int = 3,
) -> dict:
    """Runs a parameter sweep and returns what ``forcetrack sweep`` writes to ``sweep.json``.

    ``path`` is a sweep file (``grid`` left ``None``: its ``scenario``, ``metric``, ``[grid]``
    and ``[random]``), or a scenario file with ``grid`` a dict of dotted scenario keys to lists
    of values (``{"controller.kf": [500.0, 1000.0]}``) and ``metric`` the one the table sorts
    by (default ``max_force_error_motion_n``). ``duration`` cuts every point's run, like
    ``--duration``.

    ``out`` makes the sweep durable, as ``forcetrack sweep --out``: each finished point's row
    is appended to ``out/rows.jsonl`` and fsynced as it arrives, and ``sweep.json`` /
    ``sweep.csv`` are written there at the end. ``resume=True`` keeps the rows already logged
    there and runs only the other points (refused, naming what changed, when the sweep file,
    the base scenario, the forcetrack version or ``duration`` differ); ``overwrite=True``
    writes over another sweep's folder (refused otherwise). ``point_timeout`` (seconds, local
    executor with ``out``) stops a point that runs longer: a row of outcome ``error`` saying
    ``timeout``.

    ``executor=None`` runs the points on ``jobs`` local threads (0: every core) with the GIL
    released. ``executor="ray"`` sends each point to Ray as one task (retried up to
    ``max_retries`` times when its worker or node dies) that receives the point's scenario
    TOML text; Ray is joined at ``address`` (e.g. ``"127.0.0.1:6379"`` or ``"auto"``) when
    given and not yet initialized, else a local Ray is started unless ``ray.init`` was called.
    Results are fetched as they finish (up to ``batch`` at a time, at least every second). The
    base scenario's relative paths must resolve on the workers (the same checkout, or a shared
    file system).

    Either way the points, their order and their rows are those of the CLI: a dict with
    ``sweep_hash``, ``shard``, ``points_total``, ``keys``, ``metric`` and ``rows`` (one dict
    per point: ``point``, ``values``, ``outcome`` — complete, stopped, unstable, refused or
    error —, ``complete``, ``stop_reason``, ``metrics``). Unknown keys and values of the wrong
    type raise :class:`forcetrack.ForceTrackError` before anything runs.
    """
    path = os.path.abspath(os.fspath(path))
    grid = None if grid is None else {str(k): list(v) for k, v in grid.items()}
    out = None if out is None else os.path.abspath(os.fspath(out))
    common = dict(metric=metric, duration=duration)
    if executor is None:
        text = _sweep_run(
            path,
            grid,
            jobs=jobs,
            out=out,
            resume=resume,
            overwrite=overwrite,
            point_timeout=point_timeout,
            **common,
        )
        return json.loads(text)
    if executor != "ray":
        raise ValueError(f"executor must be None or 'ray', got {executor!r}")
    if point_timeout is not None:
        raise ValueError("point_timeout is for the local executor (executor=None)")
    if (resume or overwrite) and out is None:
        raise ValueError("resume and overwrite need an out folder")
    return _ray_sweep(path, grid, common, out, resume, overwrite, address, batch, max_retries)


def _ray_sweep(path, grid, common, out, resume, overwrite, address, batch, max_retries) -> dict:
    import ray

    if not ray.is_initialized():
        if address is None:
            ray.init(include_dashboard=False)
        else:
            ray.init(address=address)
    plan, scenario_path = _sweep_plan(path, grid, **common)
    log, rows = None, []
    if out is not None:
        cpus = max(int(ray.cluster_resources().get("CPU", 1)), 1)
        log, rows = _sweep_open(
            path, out, grid, jobs=cpus, resume=resume, overwrite=overwrite, **common
        )
        done = {json.loads(r)["point"] for r in rows}
        plan = [(row, text) for row, text in plan if json.loads(row)["point"] not in done]
    task = ray.remote(max_retries=max_retries)(_ray_point)
    pending = [task.remote(row, text, os.fspath(scenario_path)) for row, text in plan]
    while pending:
        want = min(max(batch, 1), len(pending))
        ready, pending = ray.wait(pending, num_returns=want, timeout=1.0)
        for row, wall_s in ray.get(ready):
            if log is not None:
                log.push(row, wall_s)
            rows.append(row)
    return json.loads(_sweep_assemble(path, rows, grid, out=out, **common))


def table(result: Mapping[str, Any], metric: Optional[str] = None) -> str:
    """A plain-text table of a sweep result: the point, its values, ``metric`` (default the
    sweep's) and the outcome, in point order."""
    metric = metric or result["metric"]
    keys = list(result["keys"])
    header = ["point", *keys, metric, "outcome"]
    lines = []
    for r in result["rows"]:
        value = (r.get("metrics") or {}).get(metric)
        cells = [str(r["point"]), *(str(r["values"].get(k)) for k in keys)]
        cells.append("—" if value is None else f"{value:.6g}")
        cells.append(r["outcome"])
        lines.append(cells)
    widths = [max([len(h)] + [len(c[i]) for c in lines]) for i, h in enumerate(header)]

    def fmt(cells: Sequence[str]) -> str:
        return " | ".join(c.ljust(w) for c, w in zip(cells, widths))

    return "\n".join([fmt(header), "-+-".join("-" * w for w in widths), *map(fmt, lines)])
