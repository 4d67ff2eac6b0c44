"""Parameter sweeps from Python: the same points and rows as ``forcetrack sweep``."""

from __future__ import annotations

import json
import os
from typing import Any, Mapping, Optional, Sequence, Union

from ._forcetrack import _sweep_assemble, _sweep_plan, _sweep_point, _sweep_run

PathLike = Union[str, "os.PathLike[str]"]


def _ray_point(pending: str, text: str, scenario_path: str) -> str:
    """One point in a Ray worker: the point's scenario text in, its row's JSON out (Rust
    objects don't pickle; text does)."""
    from ._forcetrack import _sweep_point as point

    return point(pending, text, scenario_path)


def sweep(
    path: PathLike,
    grid: Optional[Mapping[str, Sequence[Any]]] = None,
    *,
    metric: Optional[str] = None,
    duration: Optional[float] = None,
    executor: Optional[str] = None,
    jobs: int = 0,
    batch: int = 16,
) -> dict:
    """Runs a parameter sweep and returns what ``forcetrack sweep`` writes to ``sweep.json``.

    ``path`` is a sweep file (``grid`` left ``None``: its ``scenario``, ``metric``, ``[grid]``
    and ``[random]``), or a scenario file with ``grid`` a dict of dotted scenario keys to lists
    of values (``{"controller.kf": [500.0, 1000.0]}``) and ``metric`` the one the table sorts
    by (default ``max_force_error_motion_n``). ``duration`` cuts every point's run, like
    ``--duration``.

    ``executor=None`` runs the points on ``jobs`` local threads (0: every core) with the GIL
    released. ``executor="ray"`` sends each point to Ray as one task that receives the point's
    scenario TOML text (call ``ray.init`` first; without it a local Ray is started) and
    fetches the results ``batch`` at a time; the base scenario's relative paths must resolve
    on the workers (the same checkout, or a shared file system).

    Either way the points, their order and their rows are those of the CLI: a dict with
    ``sweep_hash``, ``shard``, ``points_total``, ``keys``, ``metric`` and ``rows`` (one dict
    per point: ``point``, ``values``, ``outcome`` — complete, stopped, unstable, refused or
    error —, ``complete``, ``stop_reason``, ``metrics``). Unknown keys and values of the wrong
    type raise :class:`forcetrack.ForceTrackError` before anything runs.
    """
    path = os.path.abspath(os.fspath(path))
    grid = None if grid is None else {str(k): list(v) for k, v in grid.items()}
    if executor is None:
        return json.loads(_sweep_run(path, grid, metric=metric, duration=duration, jobs=jobs))
    if executor != "ray":
        raise ValueError(f"executor must be None or 'ray', got {executor!r}")
    import ray

    if not ray.is_initialized():
        ray.init(include_dashboard=False)
    plan, scenario_path = _sweep_plan(path, grid, metric=metric, duration=duration)
    task = ray.remote(_ray_point)
    pending = [task.remote(row, text, os.fspath(scenario_path)) for row, text in plan]
    rows: list = []
    while pending:
        done, pending = ray.wait(pending, num_returns=min(max(batch, 1), len(pending)))
        rows.extend(ray.get(done))
    return json.loads(_sweep_assemble(path, rows, grid, metric=metric, duration=duration))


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
