#!/usr/bin/env python3
"""Instructions per 1 ms step, forcetrack's closed loop beside MuJoCo's bare mj_step, counted
by valgrind's callgrind: a ratio the host's speed does not move (bench/mujoco_compare.py's
wall-clock ratios move 1.4-1.7x from run to run on a shared 2-core machine).

    python3 bench/mujoco_instructions.py [--robot srs7|iiwa|panda|all] [--steps N]
                                         [--forcetrack BIN] [--pybullet-data DIR]

MuJoCo: bench/mujoco_compare.py's model of the robot's fig06-like task (same URDF, same
pressing pose, the 50 N wall), settled in the pressing pose, saved (model .mjb, integration
state); then a child Python under callgrind loads both and calls mj_step(m, d, nstep=N), with
collection only inside mj_step (--toggle-collect=mj_step): its inclusive instructions over the
number of mj_step calls. forcetrack: scale.py's count, instructions(bench --duration 3) −
instructions(bench --duration 1) over the 2000 steps between (the whole closed loop: physics,
IK, contact, sensor, control, log row). Instructions are not time (they do not see cache
misses, nor how many instructions retire per cycle), but they are the same on every run.
Prints one table; nothing is asserted.
"""

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import mujoco_compare as mc  # noqa: E402
import scale  # noqa: E402

mujoco = mc.mujoco

CHILD = """
import sys, numpy as np, mujoco
m = mujoco.MjModel.from_binary_path(sys.argv[1])
d = mujoco.MjData(m)
z = np.load(sys.argv[2])
kind = mujoco.mjtState.mjSTATE_INTEGRATION
mujoco.mj_setState(m, d, z["state"], kind)
d.ctrl[:] = z["ctrl"]
mujoco.mj_forward(m, d)
mujoco.mj_step(m, d, nstep=int(sys.argv[3]))
if d.ncon == 0:
    sys.exit("the ball left the wall")
"""


def mujoco_instructions(robot, binary, steps, tmp):
    """(instructions per mj_step of the robot's pressing model under callgrind, None) or
    (None, why not): valgrind does not decode every instruction MuJoCo's build may use."""
    check = mc.run_forcetrack(binary, ["check", robot["pose_scenario"], "--json"])
    q0 = np.array(check["initial_configuration_rad"], dtype=float)
    m, d, _info = mc.build_model(1e6, q0, "discrete", robot)
    kind = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.zeros(mujoco.mj_stateSize(m, kind))
    mujoco.mj_getState(m, d, state, kind)
    mjb = os.path.join(tmp, robot["label"] + ".mjb")
    npz = os.path.join(tmp, robot["label"] + ".npz")
    mujoco.mj_saveModel(m, mjb, None)
    np.savez(npz, state=state, ctrl=d.ctrl.copy())
    child = os.path.join(tmp, "child.py")
    with open(child, "w") as f:
        f.write(CHILD)
    out = os.path.join(tmp, robot["label"] + ".callgrind")
    p = subprocess.run(["valgrind", "--tool=callgrind", "--toggle-collect=mj_step",
                        f"--callgrind-out-file={out}", sys.executable, child, mjb, npz, str(steps)],
                       capture_output=True, text=True)
    if p.returncode != 0:
        msg = [x for x in p.stderr.splitlines() if not x.startswith("==")]
        return None, "the run under callgrind failed: " + " / ".join(msg[-2:])
    for line in p.stderr.splitlines():  # "==123== Collected : 12345" (inside mj_step only)
        if "Collected" in line:
            return int(line.split(":")[-1].strip()) / steps, None
    return None, "valgrind printed no total"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", choices=mc.ROBOTS + ("all",), default="all")
    ap.add_argument("--steps", type=int, default=2000, help="mj_step calls counted (2000)")
    ap.add_argument("--forcetrack", default=mc.DEFAULT_FORCETRACK)
    ap.add_argument("--pybullet-data")
    a = ap.parse_args()
    binary = os.path.abspath(a.forcetrack)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        a.scenario = mc.POSE_SCENARIO
        for robot in mc.pick_robots(a, tmp):
            mj, why = mujoco_instructions(robot, binary, a.steps, tmp)
            ft = scale.per_step_instructions(binary, robot["scenario"], tmp)
            print(f"[{robot['label']}] MuJoCo {mj or why}, forcetrack {ft:.0f}", file=sys.stderr)
            rows.append((robot["label"], mj, ft, why))
    print(f"Instructions per 1 ms step (callgrind), MuJoCo {mujoco.__version__} mj_step "
          "(discrete integrator, pressing) beside forcetrack's whole closed loop")
    print("| robot | MuJoCo mj_step | forcetrack closed loop | ratio |")
    print("|---|---|---|---|")
    for label, mj, ft, why in rows:
        if mj is None:
            print(f"| {label} | not counted: {why} | {ft / 1e3:.1f}k | – |")
        else:
            print(f"| {label} | {mj / 1e3:.1f}k | {ft / 1e3:.1f}k | {ft / mj:.2f}× |")


if __name__ == "__main__":
    main()
