"""forcetrack.sweep against the CLI's `forcetrack sweep`: the same points and rows."""

import json
import subprocess

import pytest

import forcetrack

SWEEP = "assets/sweeps/fig10_gains.toml"


def cli_rows(forcetrack_bin, root, tmp_path, *extra):
    out = tmp_path / "cli"
    subprocess.run(
        [str(forcetrack_bin), "sweep", str(root / SWEEP), "--duration", "0.4", "--quiet",
         "--out", str(out), *extra],
        check=True, cwd=root, capture_output=True, text=True,
    )
    return json.loads((out / "sweep.json").read_text())


def test_local_sweep_equals_the_cli(forcetrack_bin, root, tmp_path):
    cli = cli_rows(forcetrack_bin, root, tmp_path)
    py = forcetrack.sweep(root / SWEEP, duration=0.4, jobs=2)
    assert py["points_total"] == 4 and len(py["rows"]) == 4
    assert py["sweep_hash"] == cli["sweep_hash"]
    # Rows identical to the bit (floats through JSON round-trip exactly).
    assert py["rows"] == cli["rows"]
    assert [r["outcome"] for r in py["rows"]] == ["complete"] * 4


def test_grid_from_python_and_the_text_path_give_the_same_rows(root):
    grid = {"controller.kf": [500.0, 1000.0], "task.desired_force": [20.0, 50.0]}
    scenario = root / "assets" / "scenarios" / "fig10.toml"
    a = forcetrack.sweep(scenario, grid, duration=0.3)
    assert [r["values"] for r in a["rows"]] == [
        {"controller.kf": 500.0, "task.desired_force": 20.0},
        {"controller.kf": 500.0, "task.desired_force": 50.0},
        {"controller.kf": 1000.0, "task.desired_force": 20.0},
        {"controller.kf": 1000.0, "task.desired_force": 50.0},
    ]
    # What a Ray task does: each point from its scenario text alone, then assembled.
    from forcetrack._forcetrack import _sweep_assemble, _sweep_plan, _sweep_point

    plan, base = _sweep_plan(str(scenario), grid, duration=0.3)
    rows = [_sweep_point(p, text, base) for p, text in reversed(plan)]
    b = json.loads(_sweep_assemble(str(scenario), rows, grid, duration=0.3))
    assert b["rows"] == a["rows"]
    assert "max_force_error_motion_n" in forcetrack.sweep_table(a)


def test_bad_keys_raise_before_running(root):
    scenario = root / "assets" / "scenarios" / "fig10.toml"
    with pytest.raises(forcetrack.ForceTrackError, match="controller.kff"):
        forcetrack.sweep(scenario, {"controller.kff": [1.0]})
    with pytest.raises(forcetrack.ForceTrackError, match="controller.kf"):
        forcetrack.sweep(scenario, {"controller.kf": ["fast"]})
    with pytest.raises(ValueError, match="executor"):
        forcetrack.sweep(scenario, {"controller.kf": [1000.0]}, executor="dask")


def test_out_logs_rows_and_resume_runs_only_the_rest(forcetrack_bin, root, tmp_path):
    """sweep(out=...) writes what `forcetrack sweep --out` writes; resume=True keeps the
    logged rows, runs the others and ends with the uninterrupted run's files byte for byte."""
    cli_rows(forcetrack_bin, root, tmp_path)
    whole = tmp_path / "whole"
    a = forcetrack.sweep(root / SWEEP, duration=0.4, jobs=1, out=whole)
    for name in ("sweep.json", "sweep.csv"):
        assert (whole / name).read_bytes() == (tmp_path / "cli" / name).read_bytes(), name
    log = (whole / "rows.jsonl").read_bytes().splitlines(keepends=True)
    assert len(log) == 1 + 4, "a header and one line per point"
    # A sweep killed after two rows, the third torn mid-write.
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "rows.jsonl").write_bytes(b"".join(log[:3]) + log[3][:20])
    b = forcetrack.sweep(root / SWEEP, duration=0.4, jobs=1, out=cut, resume=True)
    assert b["rows"] == a["rows"]
    for name in ("sweep.json", "sweep.csv"):
        assert (cut / name).read_bytes() == (whole / name).read_bytes(), name
    lines = (cut / "rows.jsonl").read_bytes().splitlines()
    assert lines[:3] == [l.rstrip(b"\n") for l in log[:3]], "the kept rows are not rewritten"
    assert len(lines) == 5
    # The same through the Ray code path's primitives: the log opened from Python.
    from forcetrack._forcetrack import _sweep_open

    handle, done = _sweep_open(str(root / SWEEP), str(whole), duration=0.4, resume=True)
    assert sorted(json.loads(r)["point"] for r in done) == [0, 1, 2, 3]


def test_resume_refuses_a_changed_sweep_and_a_foreign_folder(root, tmp_path):
    out = tmp_path / "out"
    forcetrack.sweep(root / SWEEP, duration=0.4, out=out)
    with pytest.raises(forcetrack.ForceTrackError, match="--duration changed"):
        forcetrack.sweep(root / SWEEP, duration=0.3, out=out, resume=True)
    scenario = root / "assets" / "scenarios" / "fig10.toml"
    with pytest.raises(forcetrack.ForceTrackError, match="another sweep"):
        forcetrack.sweep(scenario, {"controller.kf": [900.0]}, duration=0.3, out=out)
    with pytest.raises(ValueError, match="out folder"):
        forcetrack.sweep(root / SWEEP, executor="ray", resume=True)
    with pytest.raises(TypeError, match="exclude"):
        forcetrack.sweep(root / SWEEP, out=out, resume=True, overwrite=True)
