"""`forcetrack run --mcap`, read by clients no one here wrote: Foxglove's `mcap` reader and
`mcap-ros2-support`'s decoder (from the ros2msg definitions in the file, no ROS installed).
Every channel decoded, its values equal to run.csv's, bit for bit.

Skipped where the two packages are missing, except in CI (which installs them)."""

import csv
import importlib.util
import math
import os
import struct
import subprocess

import pytest

PACKAGES = ("mcap", "mcap_ros2")
MISSING = [p for p in PACKAGES if importlib.util.find_spec(p) is None]
if MISSING:
    if os.environ.get("CI"):
        raise ImportError(f"CI needs {MISSING}: pip install mcap mcap-ros2-support")
    pytest.skip(f"{MISSING} not installed (pip install mcap mcap-ros2-support)", allow_module_level=True)

from mcap.reader import NonSeekingReader, make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402

PER_SAMPLE = [
    "/tf",
    "/joint_states",
    "/ft_sensor/wrench",
    "/ft_sensor/wrench_compensated",
    "/contact/wrench",
    "/tool/desired_pose",
    "/tool/compliant_pose",
    "/tool/actual_pose",
    "/force/measured",
    "/force/error",
    "/controller/target_stiffness",
    "/contact/force_marker",
]
ONCE = ["/robot_description", "/tf_static", "/wall/marker"]


def run_fig10(binary, root, d, duration):
    """fig10's first `duration` seconds with --mcap, by the binary: (mcap path, the CSV's
    columns by name, an empty cell NaN; Python's float() of the CSV's shortest round-trip
    text is the logged double)."""
    path = d / "fig10.mcap"
    subprocess.run(
        [str(binary), "run", str(root / "assets" / "scenarios" / "fig10.toml"), "--quiet",
         "--duration", str(duration), "--out", str(d / "out"), "--mcap", str(path)],
        check=True, cwd=root, capture_output=True,
    )
    with open(d / "out" / "run.csv", newline="") as f:
        rows = list(csv.reader(f))
    cols = {name: [float(r[i]) if r[i] else math.nan for r in rows[1:]]
            for i, name in enumerate(rows[0])}
    return path, cols


def same(got, want, what):
    """Bit for bit (the sign of a zero included); NaN equal to NaN."""
    bits = struct.pack("<d", got) == struct.pack("<d", want)
    assert bits or (math.isnan(got) and math.isnan(want)), f"{what}: {got!r} != {want!r}"


def decoded(path):
    """Every message decoded, by topic, in file order: (log_time, publish_time, message)."""
    out = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for schema, channel, message, msg in reader.iter_decoded_messages(log_time_order=False):
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            out.setdefault(channel.topic, []).append((message.log_time, message.publish_time, msg))
    return summary, out


def test_every_channel_decodes_to_the_csv_values(forcetrack_bin, root, tmp_path):
    path, cols = run_fig10(forcetrack_bin, root, tmp_path, 0.3)
    summary, msgs = decoded(path)
    n = len(cols["t_s"])
    assert n == 300
    assert sorted(msgs) == sorted(PER_SAMPLE + ONCE)
    counts = summary.statistics.channel_message_counts
    for ch in summary.channels.values():
        assert counts[ch.id] == (1 if ch.topic in ONCE else n), ch.topic
    for topic in PER_SAMPLE:
        assert len(msgs[topic]) == n, topic
    for i, t in enumerate(cols["t_s"]):
        ns = round(t * 1e9)
        for topic in PER_SAMPLE:
            assert msgs[topic][i][:2] == (ns, ns), topic
        js = msgs["/joint_states"][i][2]
        assert js.header.stamp.sec * 10**9 + js.header.stamp.nanosec == ns
        assert len(js.name) == len(js.velocity) == len(js.effort) == 7
        for name, q in zip(js.name, js.position):
            same(q, cols[f"q_{name}_rad"][i], name)
        for topic, kind in [("/ft_sensor/wrench", "sensor"), ("/ft_sensor/wrench_compensated", "comp"),
                            ("/contact/wrench", "true")]:
            w = msgs[topic][i][2].wrench
            for axis in "xyz":
                same(getattr(w.force, axis), cols[f"f{axis}_{kind}_n"][i], topic)
                same(getattr(w.torque, axis), cols[f"t{axis}_{kind}_nm"][i], topic)
        for topic, suffix in [("/tool/desired_pose", "_d_m"), ("/tool/compliant_pose", "_c_m"),
                              ("/tool/actual_pose", "_m")]:
            p = msgs[topic][i][2]
            assert p.header.frame_id == "task"
            for axis in "xyz":
                same(getattr(p.pose.position, axis), cols[f"{axis}{suffix}"][i], topic)
        for topic, col in [("/force/measured", "f_n"), ("/force/error", "e_f_n"),
                           ("/controller/target_stiffness", "k_n_per_m")]:
            same(msgs[topic][i][2].data, cols[col][i], topic)
        tf = msgs["/tf"][i][2]
        assert len(tf.transforms) >= 7
        assert all(x.header.stamp.sec * 10**9 + x.header.stamp.nanosec == ns for x in tf.transforms)
        arrow = msgs["/contact/force_marker"][i][2]
        assert arrow.type == 0 and len(arrow.points) == 2 and arrow.header.frame_id == "world"
    urdf = msgs["/robot_description"][0][2].data
    assert urdf == (root / "assets" / "robots" / "srs7.urdf").read_text()
    static = msgs["/tf_static"][0][2]
    children = {x.child_frame_id for x in static.transforms}
    assert {"base_link", "task", "wall", "tool_center"} <= children
    wall = msgs["/wall/marker"][0][2]
    assert wall.type == 11 and len(wall.points) % 3 == 0 and wall.points
    assert all(m[0] == 0 for topic in ONCE for m in msgs[topic])


def test_a_cut_file_reads_linearly_up_to_its_last_complete_chunk(forcetrack_bin, root, tmp_path):
    """The file cut where a killed run would have left it (no summary, a chunk half
    written): the linear reader yields every message of the complete chunks (1 MiB each,
    closed between samples), then stops."""
    path, cols = run_fig10(forcetrack_bin, root, tmp_path, 1.5)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    got = {}
    with open(cut, "rb") as f:
        reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
        with pytest.raises(Exception):
            for _, channel, _, msg in reader.iter_decoded_messages(log_time_order=False):
                got.setdefault(channel.topic, []).append(msg)
    n = len(got["/joint_states"])
    assert 0 < n < len(cols["t_s"])
    assert all(len(got[t]) == n for t in PER_SAMPLE)
    for i, js in enumerate(got["/joint_states"]):
        for name, q in zip(js.name, js.position):
            same(q, cols[f"q_{name}_rad"][i], name)


def test_the_python_run_writes_the_clis_mcap(forcetrack_bin, root, tmp_path):
    """`forcetrack.run(..., mcap=PATH)` writes what `forcetrack run --mcap` writes: the same
    messages (the file's bytes differ only where the writer records its own library name, if
    at all), and its arrays are the CSV's."""
    import forcetrack

    cli, cols = run_fig10(forcetrack_bin, root, tmp_path, 0.3)
    py = tmp_path / "py.mcap"
    run = forcetrack.run(root / "assets" / "scenarios" / "fig10.toml", duration=0.3, mcap=py)
    assert not (tmp_path / "py.mcap.partial").exists()
    for i, t in enumerate(cols["t_s"]):
        same(float(run.data["t_s"][i]), t, "t_s")
    _, want = decoded(cli)
    _, got = decoded(py)
    assert sorted(got) == sorted(want)
    for topic in want:
        assert len(got[topic]) == len(want[topic]), topic
        for (lt, pt, a), (lt2, pt2, b) in zip(got[topic], want[topic]):
            assert (lt, pt) == (lt2, pt2) and repr(a) == repr(b), topic
