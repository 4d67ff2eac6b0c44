#!/usr/bin/env python3
"""Where one closed-loop step's instructions go: callgrind's self cost of every function,
per fig06 step, grouped into the loop's stages (Rapier's multibody dynamics, Rapier's solver
machinery, forcetrack's inner loop, contact, controller, ...).

    python3 bench/profile_step.py [--forcetrack BIN] [--scenario FILE] [--top N] [--window A B]

Runs `forcetrack bench --duration 1` and `--duration 3` under `valgrind --tool=callgrind`
and takes the difference over the 2000 steps between them (1 kHz physics), so set-up and the
first second cancel out: the README's "instructions per fig06 step". `--window 3 5` counts
t = 3-5 s instead (the steady press of bench/scale.py's second window). Deterministic: the
counts repeat to the instruction. Prints a Markdown table of the stages and, with --top N,
the N costliest functions. A function is counted by its own (self) instructions, inlined
code included, in the first stage whose pattern its name matches (the order below).
Needs valgrind (callgrind_annotate). A measuring tool, not a test.
"""

import argparse
import collections
import os
import re
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# (stage, pattern on the demangled function name); the first match wins.
STAGES = [
    ("Rapier: mass matrix (composite-rigid-body) and its Cholesky factor",
     r"update_mass_matrix|factor_spd|add_mass_matrix_crba|ReusableLu::factor"),
    ("Rapier: bias forces and the free-velocity solve",
     r"update_acceleration|ReusableLu::solve_mut|cholesky_solve"),
    ("Rapier: link velocities", r"Multibody::update_velocities|jacobian_mul_coordinates"),
    ("Rapier: forward kinematics and body Jacobians (once a step)",
     r"Multibody::forward_kinematics$|body_to_parent|MultibodyJoint::jacobian$|update_body_jacobians"),
    ("Rapier: step-start check of the forward kinematics, body poses written back",
     r"forward_kinematics_at_step_start|update_rigid_bodies"),
    ("Rapier: world mass properties of the links",
     r"world_inv_inertia|world_com|update_world_mass_properties"),
    ("Rapier: joint integration", r"MultibodyJoint::integrate|integrate_multibody"),
    ("Rapier: solver set-up and stages, islands, contact graph, broad and narrow phase",
     r"rapier3d_f64::|parry3d_f64::"),
    ("forcetrack: inner loop (IK on its own model's kinematics)",
     r"forcetrack_sim::(ik|model)|nalgebra::linalg|orientation_error"),
    ("forcetrack: contact and sensor", r"forcetrack_sim::(contact|sensor|faults)"),
    ("forcetrack: controller and its observers", r"forcetrack_control"),
    ("forcetrack: arm (motor targets, efforts, state read-out)", r"forcetrack_sim::arm"),
    ("forcetrack: runner (stepping, watchdog, metrics, log row)",
     r"forcetrack_sim::|forcetrack::"),
    ("libm (sin, cos, atan2, exp)", r"sincos|__sin|__cos|atan2|__ieee754|fenv|expm1|floor"),
    ("libc (memcpy, memset)", r"memcpy|memset|memmove"),
]


def self_costs(binary, scenario, duration, tmp):
    """Self instructions per function of one `forcetrack bench` run."""
    out = os.path.join(tmp, f"cg.{duration}")
    cmd = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", binary, "bench",
           "--duration", str(duration)] + ([scenario] if scenario else [])
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    text = subprocess.run(["callgrind_annotate", "--auto=no", "--inclusive=no",
                           "--threshold=100", out], check=True, capture_output=True,
                          text=True).stdout
    costs = collections.Counter()
    for line in text.splitlines():
        m = re.match(r"\s*([\d,]+)\s+(?:\([^)]*\)\s+)?(.*)$", line)
        if not m or ":" not in m.group(2) or "PROGRAM TOTALS" in line:
            continue
        name = re.sub(r" \[.*\]$", "", m.group(2).split(":", 1)[1])
        costs[name] += int(m.group(1).replace(",", ""))
    return costs


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--forcetrack", default=os.path.join(REPO, "target", "release", "forcetrack"))
    ap.add_argument("--scenario", help="scenario file (default: the bench's fig06)")
    ap.add_argument("--top", type=int, default=0, help="also list the N costliest functions")
    ap.add_argument("--window", type=int, nargs=2, default=(1, 3), metavar=("A", "B"),
                    help="count the steps between t = A s and t = B s (default 1 3)")
    a = ap.parse_args()
    if not os.path.exists(a.forcetrack):
        sys.exit(f"profile_step: {a.forcetrack} is missing: cargo build --release")
    with tempfile.TemporaryDirectory() as tmp:
        t0, t1 = a.window
        if not 0 < t0 < t1:
            sys.exit(f"profile_step: --window {t0} {t1}: need 0 < A < B")
        one = self_costs(a.forcetrack, a.scenario, t0, tmp)
        three = self_costs(a.forcetrack, a.scenario, t1, tmp)
    steps = 1000 * (t1 - t0)
    per_step = {k: (three[k] - one[k]) / steps for k in set(one) | set(three)}
    total = sum(per_step.values())
    grouped = collections.OrderedDict((name, 0.0) for name, _ in STAGES)
    grouped["other"] = 0.0
    for name, cost in per_step.items():
        stage = next((s for s, rx in STAGES if re.search(rx, name)), "other")
        grouped[stage] += cost
    print(f"instructions per step of `{os.path.basename(a.forcetrack)} bench "
          f"{a.scenario or '(fig06)'}`: {total / 1000:.1f}k (callgrind, {t1} s run − {t0} s run, "
          f"over {steps} steps)\n")
    print("| stage | instructions per step | share |\n|---|---|---|")
    for stage, cost in grouped.items():
        print(f"| {stage} | {cost / 1000:.1f}k | {100 * cost / total:.0f} % |")
    if a.top:
        print(f"\nthe {a.top} costliest functions (self instructions per step):")
        for name, cost in sorted(per_step.items(), key=lambda kv: -kv[1])[:a.top]:
            print(f"  {cost:8.0f}  {name[:140]}")


if __name__ == "__main__":
    main()
