#!/usr/bin/env python3
"""The surface frame's limits on the arm: the smallest radius of curvature and the largest
tool speed at which it still tracks (meets the surface targets of `forcetrack run`: max
|f_d - N| <= 0.5 N and RMS <= 0.05 N in motion, the normal within 1 deg RMS, tilt <= 2 deg,
path deviation <= 1 mm RMS, no contact lost), on a convex cylinder like
assets/scenarios/cylinder_convex.toml (axis vertical, crown at x = 0.4 m) traversed over 90
deg of arc, the tool kept normal (its rate limit `orientation_rate` raised to twice the
normal's turn rate v/R, so that the limit is the loop's, not the limit's), the bundled
[controller]. The force (max, RMS, normal, path, contact) and the tilt are judged apart.

    bench/surface_limits.py [BINARY]      # default target/release/forcetrack

Prints one line a run and the limits found. Standard library only.
"""
import json, math, os, re, subprocess, sys, tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "target/release/forcetrack")


def cylinder_case(work, radius, speed):
    """A copy of cylinder_convex.toml for `radius` [m] and `speed` [m/s]."""
    c = math.sqrt(0.5)
    wall = open(os.path.join(ROOT, "assets/walls/cylinder_convex.toml")).read()
    wall = wall.replace("axis_point = [0.55, 0.0, 0.5]", f"axis_point = [{0.4 + radius!r}, 0.0, 0.5]")
    wall = wall.replace("radius = 0.15", f"radius = {radius!r}")
    wall_path = os.path.join(work, f"wall_{radius}.toml")
    open(wall_path, "w").write(wall)
    s = open(os.path.join(ROOT, "assets/scenarios/cylinder_convex.toml")).read()
    s = s.replace("../walls/cylinder_convex.toml", wall_path)
    start = [0.4 + radius - radius * c, -radius * c, 0.5]
    s = re.sub(r"^start = \[.*\]$", f"start = [{start[0]!r}, {start[1]!r}, 0.5]", s, count=1, flags=re.M)
    arc = radius * math.pi / 2
    s = re.sub(r"distance = [0-9.e-]+", f"distance = {arc!r}", s, count=1)
    s = s.replace("speed = 0.05", f"speed = {speed!r}")
    duration = 1.0 + arc / speed + 0.3 + 1.0
    s = re.sub(r"^duration = .*$", f"duration = {duration!r}", s, count=1, flags=re.M)
    path = os.path.join(work, f"cyl_{radius}_{speed}.toml")
    open(path, "w").write(s)
    return path


def run(path, out, rate):
    subprocess.run([BIN, "run", path, "--out", out, "--quiet", "--force",
                    "--set", f"task.orientation_rate={rate!r}"], capture_output=True, text=True)
    s = json.load(open(os.path.join(out, "summary.json")))
    m = s["metrics"]["surface"] if "metrics" in s else s["surface"]
    top = s["metrics"] if "metrics" in s else s
    num = lambda k: m[k] if m[k] is not None else math.inf
    force = (top["complete"] and top["contact_lost_motion_s"] == 0
             and num("max_normal_force_error_motion_n") <= 0.5
             and num("rms_normal_force_error_motion_n") <= 0.05
             and num("rms_normal_angle_error_motion_deg") <= 1.0
             and num("rms_path_deviation_motion_m") <= 1e-3)
    return force, num("max_tilt_motion_deg") <= 2.0, m


def main():
    work = tempfile.mkdtemp(prefix="surface-limits-")
    rows = []
    for radius, speed in [(r, 0.05) for r in (0.15, 0.1, 0.05, 0.03, 0.02, 0.015, 0.01)] + \
            [(0.15, v) for v in (0.1, 0.2, 0.3, 0.4, 0.6)]:
        rate = max(0.5, 2.0 * speed / radius)
        force, tilt, m = run(cylinder_case(work, radius, speed), os.path.join(work, f"out_{radius}_{speed}"), rate)
        ok = force and tilt
        print(f"R = {radius:5.3f} m  v = {speed:4.2f} m/s  v/R = {speed / radius:5.2f} rad/s: "
              f"force {'tracks' if force else 'MISSES'}, tilt {'ok' if tilt else 'MISSES'}: "
              f"max |e_N| {m['max_normal_force_error_motion_n']} N, "
              f"RMS {m['rms_normal_force_error_motion_n']} N, normal {m['rms_normal_angle_error_motion_deg']} deg RMS, "
              f"tilt max {m['max_tilt_motion_deg']} deg", flush=True)
        rows.append((radius, speed, ok))
    r_ok = [r for r, v, ok in rows if v == 0.05 and ok]
    v_ok = [v for r, v, ok in rows if r == 0.15 and ok]
    print(f"smallest radius tracked at 5 cm/s: {min(r_ok) if r_ok else 'none'} m; "
          f"largest speed tracked on R = 0.15 m: {max(v_ok) if v_ok else 'none'} m/s")


main()
