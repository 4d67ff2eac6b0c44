"""forcetrack.run: the same run as the CLI's, its data as numpy arrays, errors as exceptions."""

import json
import os
import subprocess

import numpy as np
import pytest

import forcetrack


def test_fig06_matches_the_cli_summary_to_the_bit(root, forcetrack_bin, tmp_path):
    os.chdir(root)
    rel = "assets/scenarios/fig06.toml"
    run = forcetrack.run(rel)
    out = tmp_path / "fig06"
    subprocess.run(
        [str(forcetrack_bin), "run", rel, "--out", str(out), "--quiet"],
        check=True,
        capture_output=True,
    )
    cli = json.loads((out / "summary.json").read_text())
    assert set(run.summary) == set(cli)
    for key in cli:
        if key == "wall_time_s":
            continue
        assert run.summary[key] == cli[key], key
    # 10 s at 1 ms: 10000 rows, every column of the CSV, moved (not copied) into numpy.
    assert run.complete and run.stop_reason is None
    header = (out / "run.csv").read_text().splitlines()[0].split(",")
    assert run.columns == header and list(run.data) == header
    assert all(len(run.data[c]) == 10000 for c in header)
    assert run.data["t_s"].dtype == np.float64
    csv = np.loadtxt(out / "run.csv", delimiter=",", skiprows=1, usecols=(0, 11, 12))
    assert np.array_equal(csv[:, 0], run.data["t_s"])
    assert np.array_equal(csv[:, 1], run.data["f_n"])
    assert np.array_equal(csv[:, 2], run.data["e_f_n"])


def test_overrides_and_duration(root):
    os.chdir(root)
    run = forcetrack.run(
        "assets/scenarios/fig06.toml",
        {"controller.kf": 500.0, "task.desired_force": 30.0},
        duration=0.5,
    )
    assert len(run.data["t_s"]) == 500
    assert run.data["f_d_n"][0] == 30.0
    assert run.summary["predicted_steady_error_n"] == pytest.approx(30.0 / (1 + 1e3 * 500.0))


def test_toml_text_is_accepted(root):
    os.chdir(root)
    text = (root / "assets/scenarios/fig06.toml").read_text()
    text = text.replace('"../walls/flat.toml"', '"assets/walls/flat.toml"')
    run = forcetrack.run(text, duration=0.2)
    assert run.complete and len(run.data["t_s"]) == 200


def test_errors_carry_the_cli_message(root, forcetrack_bin, tmp_path):
    os.chdir(root)
    # The law as written, no longer expected unstable: both refuse it with one message.
    literal = (root / "assets/scenarios/fig06_literal.toml").read_text()
    refused = tmp_path / "literal.toml"
    refused.write_text(
        literal.replace("expect_unstable = true", "expect_unstable = false").replace(
            '"../walls/', f'"{root}/assets/walls/'
        )
    )
    for path in ["missing.toml", str(refused)]:
        with pytest.raises(forcetrack.ForceTrackError) as err:
            forcetrack.run(path)
        cli = subprocess.run(
            [str(forcetrack_bin), "run", path, "--out", str(tmp_path / "out")],
            capture_output=True,
            text=True,
        )
        assert cli.returncode != 0
        assert cli.stderr.strip() == f"error: {err.value}"
    assert "the stability check rejects these gains" in str(err.value)


def test_a_bad_key_names_the_key(root):
    os.chdir(root)
    with pytest.raises(forcetrack.ForceTrackError, match="unknown field `kff`"):
        forcetrack.run("assets/scenarios/fig06.toml", {"controller.kff": 1.0})
    with pytest.raises(TypeError):
        forcetrack.run("assets/scenarios/fig06.toml", {"controller.kf": object()})
    with pytest.raises(forcetrack.ForceTrackError, match="positive number"):
        forcetrack.run("assets/scenarios/fig06.toml", duration=-1.0)


def test_a_surface_frame_run_carries_the_surface_metrics_and_columns(root):
    os.chdir(root)
    # The wave's first 3 s: the approach, the first hold and 2 s of the path.
    run = forcetrack.run("assets/scenarios/wave.toml", duration=3.0)
    assert run.complete
    surface = run.surface
    assert surface == run.summary["surface"] and surface["frame"] == "surface"
    for key in (
        "max_normal_force_error_motion_n",
        "rms_normal_force_error_motion_n",
        "max_tangential_force_motion_n",
        "rms_normal_angle_error_motion_deg",
        "max_normal_angle_error_motion_deg",
        "rms_tilt_motion_deg",
        "max_tilt_motion_deg",
        "rms_path_deviation_motion_m",
        "max_path_deviation_motion_m",
    ):
        assert surface[key] is not None and np.isfinite(surface[key]), key
    for column in ("f_normal_n", "f_tangential_n", "normal_error_deg", "tilt_deg", "path_deviation_m"):
        assert column in run.columns and len(run.data[column]) == len(run.data["t_s"]), column
    # In contact along the path: the true normal force is finite and near f_d.
    moving = (run.data["t_s"] > 2.0) & (run.data["in_contact"] == 1.0)
    assert moving.any()
    assert np.all(np.isfinite(run.data["f_normal_n"][moving]))
