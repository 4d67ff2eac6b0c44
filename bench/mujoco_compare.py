#!/usr/bin/env python3
"""Times forcetrack's closed-loop step against MuJoCo's bare `mj_step` on a comparable arm.

Both run in one invocation, their repeats alternating (MuJoCo, forcetrack, MuJoCo, ...) so
that machine noise hits both alike; each number is the median of the repeats. Prints a table
(or, with --json, a JSON object) of µs per 1 ms step and the ratios forcetrack / MuJoCo.

The MuJoCo model mirrors fig06: forcetrack's own assets/robots/srs7.urdf loaded by MuJoCo's URDF
compiler, root at world (-0.35, 0, 0); a position actuator on every hinge (kp = 1e6 N·m/rad, the
scenario's motor stiffness; kv = forcetrack's default critical damping 2·sqrt(kp·M_ii(q0)));
gravity compensation; the 10 mm tool ball on `tool_tip` as the only colliding arm geom; a
frictionless wall with its face at x = 0.4 m, mounted on a 1e4 N/m spring (flat.toml's k_e);
1 ms steps. The arm starts in forcetrack's initial configuration for fig06 (from
`forcetrack check ... --json`) with the motors' target 5 mm into the wall, so the ball presses
it with about 50 N (fig06's desired force).

--robot iiwa / panda does the same on the KUKA iiwa and the Franka Panda as pybullet_data ships
them (kuka_iiwa/model.urdf, franka_panda/panda.urdf): forcetrack runs bench/scale.py's fig06-like
scenario for that robot (its tool and sensor links, the iiwa's 10 cm probe on link 7, the
Panda's fingers locked at 2 cm, its base at x = -0.2 m and start at z = 0.5 m), and the MuJoCo
model is built from the same URDF in the same way, with its <visual> and <collision> elements
(meshes) stripped first (only the tool ball, added at the scenario's tool offset, collides) and
the locked joints made fixed. --robot all runs the three, alternated robot by robot, and
prints one table with a row per robot.

See bench/README.md for what the comparison does and does not mean. Not part of the tests.

Usage: python3 bench/mujoco_compare.py [--robot srs7|iiwa|panda|all] [--scenario FILE]
       [--pybullet-data DIR] [--forcetrack BIN] [--json]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET

import numpy as np

try:
    import mujoco
except ImportError:
    sys.exit("mujoco_compare: the `mujoco` Python package is missing: pip install mujoco")

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
URDF = os.path.join(REPO, "assets", "robots", "srs7.urdf")
# The MuJoCo side always mirrors fig06 (every bundled scenario shares its arm, base, start and
# motor stiffness); --scenario only picks what forcetrack runs.
POSE_SCENARIO = os.path.join(REPO, "assets", "scenarios", "fig06.toml")
DEFAULT_FORCETRACK = os.path.join(REPO, "target", "release", "forcetrack")

DT = 1e-3  # fig06 physics_dt [s]
BASE_XYZ = (-0.35, 0.0, 0.0)  # fig06 [robot] base_xyz
TOOL_LINK = "tool_tip"  # fig06 [tool] link
BALL_RADIUS = 0.01  # fig06 [tool] radius [m]
WALL_X = 0.4  # flat.toml: the plane x = 0.4 m, normal -x ...
WALL_CENTER_YZ = (0.0, 0.5)  # ... centred at z = 0.5 m,
WALL_HALF_YZ = (0.15, 0.4)  # 0.3 m across (y), 0.8 m along the motion (z)
WALL_HALF_THICKNESS = 0.05
WALL_STIFFNESS = 1e4  # flat.toml k_e [N/m], no damping, no friction
# forcetrack's wall is a massless spring (f = k_e·penetration). MuJoCo's soft contact is not a
# spring in N/m (its force follows the servo's acceleration, not the depth), so the wall here is
# a light plate on a slide joint with stiffness k_e, touched through a stiff contact.
WALL_MASS = 0.1  # [kg]: the plate's own mode, sqrt(k_e/m) = 316 rad/s, stays far above the task
CONTACT_SOLREF = (2 * DT, 1.0)  # timeconst 2·dt (MuJoCo's stiffest safe), critically damped
PRESS_DEPTH = 0.005  # motor target 5 mm into the wall: k_e · 5 mm = 50 N = fig06's f_d
WARMUP_STEPS = 2000
# The start-pose check's offset on every joint [rad], pulled back by the servos: kp·1e-5 = 10 N·m
# stays under every joint's effort (the Panda's wrist: 12 N·m). Kicks that saturate the motors
# (1e-4 on the srs7, 1e-3 on the iiwa) did not always come back within 2 s: the `discrete`
# integrator is implicit in the unclamped kp. The timed runs stay far below saturation.
HOLD_KICK = 1e-5
CONTROL_PERIOD_STEPS = 2  # fig06 control_period 2 ms: the sliding run sets ctrl every 2 steps
SLIDE_AMPLITUDE = 0.2  # sliding run: ball z = z0 + A·(1 − cos(2π t / T)), up to +0.4 m ...
SLIDE_PERIOD = 16.0  # ... [s]: peak speed 7.9 cm/s (fig06: 0.4 m in 8 s, peak 9.4 cm/s)
INTEGRATORS = {
    "discrete": mujoco.mjtIntegrator.mjINT_DISCRETE
    if hasattr(mujoco.mjtIntegrator, "mjINT_DISCRETE")
    else None,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}  # not Euler: it integrates the actuators' kv explicitly and cannot hold kp = 1e6 at 1 ms


# ---------------------------------------------------------------------------------------------
# robots: the srs7 of fig06, and the iiwa and Panda of bench/scale.py's fig06-like task

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import scale  # noqa: E402  (bench/scale.py: the iiwa's and Panda's forcetrack scenarios)

ROBOTS = ("srs7", "iiwa", "panda")


def srs7_robot(scenario):
    """fig06's srs7: its URDF as it is (primitives only), its own tool-tip ball."""
    return {"label": "srs7", "urdf": URDF, "mj_urdf": URDF, "scenario": scenario,
            "pose_scenario": POSE_SCENARIO, "tool_link": TOOL_LINK, "offset": None,
            "base_xyz": BASE_XYZ, "locked": {}}


def published_robot(label, pyb, tmp):
    """The iiwa or the Panda: bench/scale.py's scenario (written to tmp) and its arguments.

    Returns None when pybullet_data has no such URDF."""
    kw = scale.pybullet_robot(label, pyb)
    if kw is None:
        return None
    path = os.path.join(tmp, f"{label}.toml")
    with open(path, "w") as f:
        f.write(scale.fig06_like(wall=scale.FLAT, name=f"scale_{label}", **kw))
    return {"label": label, "urdf": kw["urdf"], "mj_urdf": strip_urdf(kw["urdf"], kw.get("locked"), tmp),
            "scenario": path, "pose_scenario": path, "tool_link": kw["tool_link"],
            "offset": kw.get("offset", (0.0, 0.0, 0.0)), "base_xyz": kw.get("base_xyz", BASE_XYZ),
            "locked": kw.get("locked") or {}}


def rpy_matrix(rpy):
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(y)·Ry(p)·Rx(r)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def lock_joint(joint, value):
    """Makes a URDF joint fixed at `value` (m or rad along/about its axis; prismatic only)."""
    if joint.get("type") != "prismatic":
        sys.exit(f"mujoco_compare: cannot lock {joint.get('name')} ({joint.get('type')})")
    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
    rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()]
    axis_el = joint.find("axis")
    axis = np.array([float(v) for v in (axis_el.get("xyz") if axis_el is not None else "1 0 0").split()])
    xyz = xyz + value * (rpy_matrix(rpy) @ axis)
    origin.set("xyz", " ".join(repr(float(v)) for v in xyz))
    joint.set("type", "fixed")
    for tag in ("axis", "limit", "mimic", "dynamics", "safety_controller"):
        for el in joint.findall(tag):
            joint.remove(el)


def strip_urdf(path, locked, tmp):
    """A copy of the URDF for MuJoCo's compiler: every <visual> and <collision> removed (their
    meshes need not resolve; only the tool ball collides, added later), every <dynamics>
    removed (forcetrack's URDF reader ignores joint damping and friction; the iiwa has 0.5
    N·m·s/rad) and the locked joints, and the joints that mimic them, made fixed at their
    values (forcetrack's locked_joints)."""
    tree = ET.parse(path)
    root = tree.getroot()
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    for joint in root.iter("joint"):
        for el in joint.findall("dynamics"):
            joint.remove(el)
    values = dict(locked or {})
    for joint in root.iter("joint"):
        mimic = joint.find("mimic")
        if mimic is not None and mimic.get("joint") in values:
            values[joint.get("name")] = (float(mimic.get("multiplier", 1.0)) * values[mimic.get("joint")]
                                         + float(mimic.get("offset", 0.0)))
    for joint in root.iter("joint"):
        if joint.get("name") in values:
            lock_joint(joint, values[joint.get("name")])
    out = os.path.join(tmp, "mj_" + os.path.basename(path))
    tree.write(out)
    return out


def pick_robots(a, tmp):
    """[robot, ...] for --robot; exits when pybullet_data lacks one asked for."""
    labels = ROBOTS if a.robot == "all" else (a.robot,)
    pyb = scale.pybullet_data_dir(a.pybullet_data)
    pyb = os.path.abspath(pyb) if pyb else None  # the scenarios live in a temporary folder
    out = []
    for label in labels:
        r = srs7_robot(a.scenario) if label == "srs7" else published_robot(label, pyb, tmp)
        if r is None:
            sys.exit(f"mujoco_compare: no {label} URDF under pybullet_data ({pyb}): pip install "
                     "pybullet, or pass --pybullet-data DIR")
        out.append(r)
    return out


# ---------------------------------------------------------------------------------------------
# forcetrack side


def run_forcetrack(binary, args):
    cmd = [binary] + args
    for attempt in range(3):
        try:
            p = subprocess.run(cmd, capture_output=True, text=True, check=False)
            break
        except FileNotFoundError:  # cargo may be relinking the binary this very moment
            if attempt == 2:
                sys.exit(f"mujoco_compare: {binary} vanished: run `cargo build --release`")
            time.sleep(2.0)
    if p.returncode != 0:
        sys.exit(
            f"mujoco_compare: `{' '.join(cmd)}` failed (exit {p.returncode}):\n{p.stderr.strip()}"
        )
    try:
        return json.loads(p.stdout)
    except json.JSONDecodeError:
        sys.exit(f"mujoco_compare: `{' '.join(cmd)}` printed no JSON:\n{p.stdout}")


def forcetrack_bench(binary, scenario):
    out = run_forcetrack(binary, ["bench", scenario, "--json"])
    return {
        "us_per_step": float(out["us_per_step"]),
        "breakdown_us": {k: float(v) for k, v in (out.get("breakdown_us") or {}).items()},
        "physics_steps": out.get("physics_steps"),
        "scenario": out.get("scenario"),
        "complete": out.get("complete", True),  # false: its watchdog stopped the run early
    }


# ---------------------------------------------------------------------------------------------
# MuJoCo side


def arm_spec(robot, integrator):
    """The arm from its URDF: options, base position, gravity compensation, the tool ball."""
    spec = mujoco.MjSpec.from_file(robot["mj_urdf"])
    # MuJoCo's URDF compiler takes srs7 as it is (primitives only, no meshes); the iiwa's and
    # Panda's copies have their visual and collision elements (meshes) removed. Its URDF
    # defaults: discardvisual on (visual-only geoms dropped), fusestatic on (the bodies hung on
    # fixed joints or massless, e.g. base_link, ft_sensor, tool, tool_tip, are merged into their
    # parents when compiling: geoms move with them, so the ball is found by its geom name).
    spec.option.timestep = DT
    spec.option.integrator = INTEGRATORS[integrator]
    spec.worldbody.first_body().pos = list(robot["base_xyz"])  # the URDF root hangs off world
    for body in spec.bodies:
        body.gravcomp = 1.0  # forcetrack compensates gravity every step

    # Only the tool ball collides (forcetrack's default: no link colliders, no self-collisions).
    # With contype = conaffinity = 0 the link cylinders count as visual and are discarded.
    for geom in spec.geoms:
        geom.contype = 0
        geom.conaffinity = 0
    tip = spec.body(robot["tool_link"])
    ball = None
    if robot["offset"] is None:  # srs7.urdf already has this collision sphere
        ball = next((g for g in tip.geoms if g.type == mujoco.mjtGeom.mjGEOM_SPHERE), None)
    if ball is None:  # the scenario's [tool] offset from its link (add one if a copy lacks it)
        ball = tip.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=list(robot["offset"] or (0, 0, 0)))
    ball.name = "tool_ball"
    ball.size = [BALL_RADIUS, 0, 0]
    ball.contype = 1
    ball.conaffinity = 1
    ball.condim = 1  # frictionless, as flat.toml
    return spec


def add_wall(spec):
    """flat.toml's wall: a box face at x = WALL_X on a light plate sprung at k_e."""
    plate = spec.worldbody.add_body(
        name="wall",
        pos=[WALL_X + WALL_HALF_THICKNESS, WALL_CENTER_YZ[0], WALL_CENTER_YZ[1]],
    )
    plate.mass = WALL_MASS
    plate.inertia = [WALL_MASS * 0.1] * 3
    plate.explicitinertial = True
    spring = plate.add_joint(name="wall_x", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
    spring.stiffness = [WALL_STIFFNESS, 0, 0]  # MuJoCo 4.x: joint stiffness is a 3-vector
    spring.damping = [0.0, 0, 0]
    wall = plate.add_geom(
        name="wall",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[WALL_HALF_THICKNESS, WALL_HALF_YZ[0], WALL_HALF_YZ[1]],
    )
    wall.contype = 1
    wall.conaffinity = 1
    wall.condim = 1
    wall.priority = 1  # the wall's solref wins over the ball's default
    wall.solref = list(CONTACT_SOLREF)


def add_actuators(spec, kp):
    """A position actuator on every hinge; returns the hinges' names."""
    hinges = [j.name for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_HINGE]
    for name in hinges:
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, kv=0.0)  # kv set per joint below, once M(q0) is known
    # The URDF efforts arrive as the joints' actuatorfrcrange (a clamp on the actuator torque),
    # like forcetrack's motor_max_force.
    return hinges


def set_damping(m, d, kp, arm_v, integrator):
    """kv per joint from M(q0) (d at q0); returns (kv, kv_critical)."""
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    # forcetrack's default motor damping: critical per joint, 2·sqrt(k·M_ii(q0)).
    kv_critical = 2.0 * np.sqrt(kp * np.diag(M)[arm_v])
    kv = kv_critical
    if integrator != "discrete":
        # Only `discrete` integrates the actuator stiffness implicitly. With implicit damping
        # and explicit stiffness a joint is stable for kv > kp·dt/2 whatever its inertia;
        # critical damping alone diverges on the light wrist joints.
        kv = np.maximum(kv_critical, kp * DT)
    m.actuator_biasprm[:, 2] = -kv
    return kv, kv_critical


def press_and_settle(m, d, q0, arm_q, arm_v):
    """Targets the ball PRESS_DEPTH into the wall, q = q0 + J⁺·(depth, 0, 0), and settles."""
    ball_id = m.geom("tool_ball").id
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacGeom(m, d, jac, None, ball_id)
    q_press = q0 + np.linalg.pinv(jac[:, arm_v]) @ np.array([PRESS_DEPTH, 0.0, 0.0])
    d.qpos[arm_q] = q_press
    d.ctrl[:] = q_press
    mujoco.mj_forward(m, d)
    for _ in range(WARMUP_STEPS):
        mujoco.mj_step(m, d)
    return q_press


def free_hold(m, q0, q_start, arm_q):
    """(data after WARMUP_STEPS steps from q_start with ctrl = q0 and contacts off, the ball
    centre at q0)."""
    free = mujoco.MjData(m)
    free.qpos[arm_q] = q0
    free.ctrl[:] = q0
    mujoco.mj_kinematics(m, free)
    ball0 = free.geom_xpos[m.geom("tool_ball").id].copy()
    free.qpos[arm_q] = q_start
    mujoco.mj_forward(m, free)
    flags = m.opt.disableflags
    m.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_CONTACT
    try:
        for _ in range(WARMUP_STEPS):
            mujoco.mj_step(m, free)
    finally:
        m.opt.disableflags = flags
    return free, ball0


def start_pose_check(m, d, q0, arm_q, arm_v):
    """Sanity of the model, from forcetrack's start pose q0 (`d` settled, pressing).

    Free hold: contacts off, ctrl = q0, WARMUP_STEPS steps from q0 (how far the arm drifts
    under gravity compensation and the actuators) and from q0 + HOLD_KICK on every joint (how
    far it is from q0 after them: the servos pull it back). Pressing: the gravity torque the
    compensation carries, and actuator + contact torque (~0 when the motors only push the
    wall and do not hold the arm up)."""
    ball_id = m.geom("tool_ball").id
    free, ball0 = free_hold(m, q0, q0, arm_q)
    kicked, _ = free_hold(m, q0, q0 + HOLD_KICK, arm_q)
    rest = d.qfrc_actuator[arm_v] + d.qfrc_constraint[arm_v]  # gravity: qfrc_passive's gravcomp
    return {
        "ball_xyz_at_q0_m": [round(float(v), 6) for v in ball0],
        "free_hold_max_joint_error_rad": float(np.abs(free.qpos[arm_q] - q0).max()),
        "free_hold_ball_drift_mm": 1e3 * float(np.linalg.norm(free.geom_xpos[ball_id] - ball0)),
        "free_hold_max_speed": float(np.abs(free.qvel).max()),
        "kicked_hold_kick_rad": HOLD_KICK,
        "kicked_hold_max_joint_error_rad": float(np.abs(kicked.qpos[arm_q] - q0).max()),
        "gravity_torque_compensated_max_n_m": float(np.abs(d.qfrc_gravcomp[arm_v]).max()),
        "pressing_actuator_torque_max_n_m": float(np.abs(d.qfrc_actuator[arm_v]).max()),
        "pressing_torque_residual_max_n_m": float(np.abs(rest).max()),
    }


def build_model(kp, q0, integrator, robot):
    """The robot's arm from its URDF, with actuators, the tool ball and the wall added via MjSpec.

    Returns (model, data, info): `data` settled in the pressing pose, `info` a summary plus
    "arm_dofs" (the hinge dof indices) and "q_press" (the motors' targets).
    """
    spec = arm_spec(robot, integrator)
    add_wall(spec)
    hinges = add_actuators(spec, kp)
    m = spec.compile()
    d = mujoco.MjData(m)
    if len(hinges) != len(q0):
        sys.exit(f"mujoco_compare: {len(hinges)} hinges in MuJoCo, {len(q0)} in forcetrack's pose")
    arm_q = np.array([m.joint(n).qposadr[0] for n in hinges])
    arm_v = np.array([m.joint(n).dofadr[0] for n in hinges])

    d.qpos[arm_q] = q0
    mujoco.mj_forward(m, d)
    kv, kv_critical = set_damping(m, d, kp, arm_v, integrator)
    ball_x0 = float(d.geom_xpos[m.geom("tool_ball").id][0])
    q_press = press_and_settle(m, d, q0, arm_q, arm_v)
    ncon, force = contact_force(m, d)
    if ncon == 0:
        sys.exit(f"mujoco_compare: {robot['label']}: the tool ball does not press the wall after settling")
    info = {
        "integrator": integrator,
        "timestep_s": float(m.opt.timestep),
        "nq": int(m.nq),
        "nu": int(m.nu),
        "nbody": int(m.nbody),
        "ngeom": int(m.ngeom),
        "kp_n_m_per_rad": kp,
        "kv_n_m_s_per_rad": [round(float(x), 2) for x in kv],
        "kv_critical_n_m_s_per_rad": [round(float(x), 2) for x in kv_critical],
        "ball_x_at_q0_m": ball_x0,
        "contacts": ncon,
        "contact_force_n": force,
        "wall_compression_mm": 1e3 * float(d.qpos[m.joint("wall_x").qposadr[0]]),
        "contact_penetration_mm": -1e3 * min(float(d.contact[i].dist) for i in range(d.ncon)),
        "max_speed_after_settling": float(np.abs(d.qvel).max()),  # ~0: settled, not diverging
        "solver_iterations_static": int(d.solver_niter[0]),
        "start_pose_check": start_pose_check(m, d, q0, arm_q, arm_v),
        "arm_dofs": arm_v,
        "arm_qpos": arm_q,
        "q_press": q_press,
    }
    return m, d, info


def contact_force(m, d):
    """(number of contacts, |total contact force| [N])."""
    f6 = np.zeros(6)
    total = np.zeros(3)
    for i in range(d.ncon):
        mujoco.mj_contactForce(m, d, i, f6)
        frame = d.contact[i].frame.reshape(3, 3)  # rows: the contact frame's axes in world
        total += frame.T @ f6[:3]
    return int(d.ncon), float(np.linalg.norm(total))


def slide_targets(m, info, n_chunks):
    """The ctrl of each control period for the sliding run: the pressed ball up the wall and back.

    Joint targets come from position IK of the ball centre, 2.5 mm apart in z, interpolated.
    A position actuator pushes kp·(ctrl − q) − kv·q̇; with ctrl = q* + (kv/kp)·q̇* that is
    kp·(q* − q) + kv·(q̇* − q̇), a motor with a velocity target like forcetrack's (Rapier's
    set_motor(target_pos, target_vel, k, d)). Without it the damping drags against the motion.
    """
    arm_q, arm_v = info["arm_qpos"], info["arm_dofs"]
    ball_id = m.geom("tool_ball").id
    scratch = mujoco.MjData(m)
    q = info["q_press"].copy()
    scratch.qpos[arm_q] = q
    mujoco.mj_kinematics(m, scratch)
    x0, y0, z0 = (float(v) for v in scratch.geom_xpos[ball_id])
    zs = z0 + np.linspace(0.0, 2.0 * SLIDE_AMPLITUDE, 161)
    qs = np.zeros((len(zs), len(q)))
    jac = np.zeros((3, m.nv))
    for i, z in enumerate(zs):
        goal = np.array([x0, y0, z])
        for _ in range(20):
            scratch.qpos[arm_q] = q
            mujoco.mj_kinematics(m, scratch)
            err = goal - scratch.geom_xpos[ball_id]
            if np.linalg.norm(err) < 1e-10:
                break
            mujoco.mj_comPos(m, scratch)  # mj_jac* needs it: after mj_kinematics alone J = 0
            mujoco.mj_jacGeom(m, scratch, jac, None, ball_id)
            q = q + np.linalg.pinv(jac[:, arm_v]) @ err
        qs[i] = q

    period = CONTROL_PERIOD_STEPS * DT
    t = (np.arange(n_chunks) + 1) * period
    z = z0 + SLIDE_AMPLITUDE * (1.0 - np.cos(2.0 * np.pi * t / SLIDE_PERIOD))
    qt = np.stack([np.interp(z, zs, qs[:, j]) for j in range(qs.shape[1])], axis=1)
    qdot = np.gradient(qt, period, axis=0) if n_chunks > 1 else np.zeros_like(qt)
    kv_over_kp = -m.actuator_biasprm[:, 2] / m.actuator_gainprm[:, 0]
    return np.ascontiguousarray(qt + kv_over_kp[None, :] * qdot)


def has_nstep():
    """Whether this mujoco's mj_step takes `nstep` (it does in 4.x)."""
    try:
        m = mujoco.MjModel.from_xml_string("<mujoco/>")
        mujoco.mj_step(m, mujoco.MjData(m), nstep=2)
        return True
    except TypeError:
        return False


class MujocoTimer:
    """Times, from the same settled state each time: mj_step(nstep=N) and a Python loop of
    mj_step while pressing still, and the sliding run (ctrl every 2 ms)."""

    def __init__(self, m, d, info, steps):
        self.m, self.d, self.steps = m, d, steps
        self.kind = mujoco.mjtState.mjSTATE_INTEGRATION  # qpos, qvel, act, ctrl, warmstart, ...
        self.state = np.zeros(mujoco.mj_stateSize(m, self.kind))
        mujoco.mj_getState(m, d, self.state, self.kind)
        self.ctrl0 = d.ctrl.copy()
        self.nstep = has_nstep()
        self.targets = slide_targets(m, info, max(1, steps // CONTROL_PERIOD_STEPS))
        self.slide_check = self._dry_slide()

    def _reset(self):
        mujoco.mj_setState(self.m, self.d, self.state, self.kind)
        self.d.ctrl[:] = self.ctrl0
        mujoco.mj_forward(self.m, self.d)

    def _dry_slide(self):
        """Runs the sliding trajectory once, untimed, watching the contact all along."""
        m, d = self.m, self.d
        ball_id = m.geom("tool_ball").id
        self._reset()
        forces, zs, iters, lost_at = [], [], [], None
        for k, target in enumerate(self.targets):
            d.ctrl[:] = target
            for _ in range(CONTROL_PERIOD_STEPS):
                mujoco.mj_step(m, d)
                iters.append(int(d.solver_niter[0]))
            if d.ncon == 0 and lost_at is None:
                lost_at = (k + 1) * CONTROL_PERIOD_STEPS * DT
            if k % 25 == 0:
                forces.append(contact_force(m, d)[1])
                zs.append(float(d.geom_xpos[ball_id][2]))
        self._reset()
        return {
            "contact_held": lost_at is None,
            "contact_lost_at_s": lost_at,
            "force_n_range": [min(forces), max(forces)],
            "ball_z_range_m": [min(zs), max(zs)],
            "mean_solver_iterations": float(np.mean(iters)),
        }

    def _check(self, what):
        ncon, force = contact_force(self.m, self.d)
        if ncon == 0:
            sys.exit(f"mujoco_compare: the ball lost the wall during the {what} run")
        return ncon, force

    def repeat(self):
        m, d, n = self.m, self.d, self.steps
        step = mujoco.mj_step
        out = {}
        if self.nstep:
            self._reset()
            t = time.perf_counter()
            step(m, d, nstep=n)
            out["nstep_us"] = (time.perf_counter() - t) / n * 1e6
            self._check("nstep")

        self._reset()
        t = time.perf_counter()
        for _ in range(n):
            step(m, d)
        out["loop_us"] = (time.perf_counter() - t) / n * 1e6
        out["contacts"], out["force_n"] = self._check("Python-loop")

        self._reset()
        ctrl, chunk = d.ctrl, CONTROL_PERIOD_STEPS
        t = time.perf_counter()
        if self.nstep:
            for target in self.targets:
                ctrl[:] = target
                step(m, d, nstep=chunk)
        else:
            for target in self.targets:
                ctrl[:] = target
                for _ in range(chunk):
                    step(m, d)
        out["slide_us"] = (time.perf_counter() - t) / (len(self.targets) * chunk) * 1e6
        self._reset()
        return out


# ---------------------------------------------------------------------------------------------


NOISE_NOTE = ("both sides ran in this one invocation, their repeats alternated; the host is "
              "shared and noisy, so take the ratios as a rough size")


def parse_args():
    ap = argparse.ArgumentParser(
        description="Compare forcetrack's closed-loop step with MuJoCo's mj_step on the srs7 arm "
        "(or the KUKA iiwa, the Franka Panda, or all three)."
    )
    ap.add_argument(
        "--robot",
        choices=ROBOTS + ("all",),
        default="srs7",
        help="srs7 (default: fig06), iiwa or panda (bench/scale.py's fig06-like task on the "
        "pybullet_data URDFs), or all: one table, a row per robot",
    )
    ap.add_argument(
        "--scenario",
        default=POSE_SCENARIO,
        help="the scenario forcetrack benchmarks on the srs7 (default: assets/scenarios/fig06.toml); "
        "the MuJoCo model always mirrors fig06",
    )
    ap.add_argument(
        "--pybullet-data",
        help="the pybullet_data folder for the iiwa and the Panda (default: import pybullet_data); "
        "it needs their meshes: forcetrack resolves every mesh file of a URDF, so "
        "tests/fixtures/robots (the same URDFs, no meshes) does not do",
    )
    ap.add_argument(
        "--forcetrack",
        default=DEFAULT_FORCETRACK,
        help="the forcetrack binary (default: target/release/forcetrack)",
    )
    ap.add_argument("--steps", type=int, default=20000, help="MuJoCo steps per repeat (20000)")
    ap.add_argument("--repeats", type=int, default=3, help="repeats of each side (3)")
    ap.add_argument("--kp", type=float, default=1e6, help="MuJoCo actuator kp [N·m/rad] (1e6)")
    ap.add_argument(
        "--integrator",
        choices=[k for k, v in INTEGRATORS.items() if v is not None],
        default="discrete" if INTEGRATORS["discrete"] is not None else "implicitfast",
        help="MuJoCo integrator (default: discrete, the one that holds kp = 1e6 with critical "
        "damping at 1 ms; implicitfast raises kv to kp·dt)",
    )
    ap.add_argument("--json", action="store_true", help="print one JSON object instead")
    a = ap.parse_args()
    if a.steps < CONTROL_PERIOD_STEPS or a.repeats < 1:
        ap.error("--steps must be >= 2 and --repeats >= 1")
    return a


def find_binary(binary, scenario):
    if not os.path.isfile(binary):
        time.sleep(2.0)  # cargo may be relinking it
    if not os.path.isfile(binary):
        sys.exit(
            f"mujoco_compare: no forcetrack binary at {binary}: "
            "run `cargo build --release` in the repository root (or pass --forcetrack)"
        )
    if not os.path.isfile(scenario):
        sys.exit(f"mujoco_compare: no scenario file {scenario}")


def describe_urdf(robot):
    if robot["label"] == "srs7":
        return f"srs7 from {os.path.relpath(URDF, REPO)}"
    locked = "".join(f", {k} locked at {v:g}" for k, v in robot["locked"].items())
    return f"{robot['label']} from {robot['urdf']} (visual and collision elements stripped{locked})"


def log_start_pose(c, log):
    x, y, z = c["ball_xyz_at_q0_m"]
    log(
        f"  start pose: ball centre ({x:.4f}, {y:.4f}, {z:.4f}) m at forcetrack's q0; free hold "
        f"(contacts off, {WARMUP_STEPS} steps): joints within {c['free_hold_max_joint_error_rad']:.1e} rad, "
        f"ball drift {c['free_hold_ball_drift_mm']:.4f} mm; from q0 + {c['kicked_hold_kick_rad']:g} rad "
        f"back within {c['kicked_hold_max_joint_error_rad']:.1e} rad; pressing: gravity torque up to "
        f"{c['gravity_torque_compensated_max_n_m']:.1f} N·m compensated, actuators "
        f"{c['pressing_actuator_torque_max_n_m']:.1f} N·m, residual actuator + contact "
        f"{c['pressing_torque_residual_max_n_m']:.1e} N·m"
    )


def shown(path):
    """A path as the log shows it: relative when inside the repository."""
    rel = os.path.relpath(path)
    return rel if not rel.startswith("..") else path


def prepare(robot, a, binary, log):
    """Builds and checks one robot's MuJoCo model; returns its context for the repeats."""
    check = run_forcetrack(binary, ["check", robot["pose_scenario"], "--json"])
    q0 = np.array(check["initial_configuration_rad"], dtype=float)
    log(
        f"MuJoCo {mujoco.__version__}: {describe_urdf(robot)}, "
        f"{a.integrator} integrator, kp {a.kp:g} N·m/rad, dt {DT * 1e3:g} ms"
    )
    m, d, info = build_model(a.kp, q0, a.integrator, robot)
    log(
        f"  pressing: {info['contacts']} contact(s), |F| = {info['contact_force_n']:.1f} N "
        f"(wall spring compressed {info['wall_compression_mm']:.2f} mm, "
        f"contact penetration {info['contact_penetration_mm']:.3f} mm)"
    )
    log_start_pose(info["start_pose_check"], log)
    timer = MujocoTimer(m, d, info, a.steps)
    sc = timer.slide_check
    if sc["contact_held"]:
        log(
            f"  sliding: ball z {sc['ball_z_range_m'][0]:.3f} to {sc['ball_z_range_m'][1]:.3f} m, "
            f"|F| {sc['force_n_range'][0]:.1f} to {sc['force_n_range'][1]:.1f} N, contact held"
        )
    else:
        log(f"  sliding: the ball left the wall at t = {sc['contact_lost_at_s']:.3f} s "
            "(its timing is shown but is not a pressing run)")
    if not timer.nstep:
        log("  this mujoco's mj_step has no nstep argument: timing the Python loop only")
    for key in ("arm_dofs", "arm_qpos", "q_press"):
        info.pop(key)
    return {"robot": robot, "timer": timer, "info": info, "mj_runs": [], "ft_runs": []}


def run_repeats(ctxs, a, binary, log):
    """The repeats, MuJoCo then forcetrack, robot after robot, a.repeats times."""
    for r in range(a.repeats):
        for c in ctxs:
            who = "" if len(ctxs) == 1 else f"{c['robot']['label']}: "
            log(f"repeat {r + 1}/{a.repeats}: {who}MuJoCo, {a.steps} steps x 3 ways ...")
            c["mj_runs"].append(c["timer"].repeat())
            log(f"repeat {r + 1}/{a.repeats}: {who}forcetrack bench "
                f"{shown(c['robot']['scenario'])} ...")
            c["ft_runs"].append(forcetrack_bench(binary, c["robot"]["scenario"]))
    if not all(x["complete"] for c in ctxs for x in c["ft_runs"]):
        print("mujoco_compare: warning: a forcetrack run stopped early (see `forcetrack run`)",
                  file=sys.stderr)


def summarize(c, a, binary):
    """One robot's result object (the --json object of a one-robot run)."""
    mj_runs, ft_runs, timer = c["mj_runs"], c["ft_runs"], c["timer"]
    mj_nstep = statistics.median(x["nstep_us"] for x in mj_runs) if timer.nstep else None
    mj_loop = statistics.median(x["loop_us"] for x in mj_runs)
    mj_slide = statistics.median(x["slide_us"] for x in mj_runs)
    mj_bare = mj_nstep if mj_nstep is not None else mj_loop
    ft_full = statistics.median(x["us_per_step"] for x in ft_runs)
    ft_phys = statistics.median(x["breakdown_us"].get("physics", float("nan")) for x in ft_runs)
    # The breakdown of the run whose total is the median (the parts of one run add up).
    ft_mid = sorted(ft_runs, key=lambda x: x["us_per_step"])[len(ft_runs) // 2]["breakdown_us"]
    result = {} if c["robot"]["label"] == "srs7" else {"robot": c["robot"]["label"]}
    result.update({
        "mujoco_version": mujoco.__version__,
        "statistic": f"median of {a.repeats} repeats, MuJoCo and forcetrack alternated",
        "mujoco": {
            "model": c["info"],
            "sliding_run": timer.slide_check,
            "steps_per_repeat": a.steps,
            "nstep_available": timer.nstep,
            "us_per_step_nstep": mj_nstep,
            "us_per_step_python_loop": mj_loop,
            "us_per_step_sliding": mj_slide,
            "runs": mj_runs,
        },
        "forcetrack": {
            "binary": binary,
            "scenario": c["robot"]["scenario"],
            "us_per_step": ft_full,
            "physics_us": ft_phys,
            "breakdown_us": ft_mid,
            "runs": ft_runs,
        },
        "ratios": {
            "full_over_mj_step": ft_full / mj_bare,
            "physics_over_mj_step": ft_phys / mj_bare,
            "full_over_mj_python_loop": ft_full / mj_loop,
            "full_over_mj_sliding": ft_full / mj_slide,
            "physics_over_mj_sliding": ft_phys / mj_slide,
        },
    })
    return result


def print_one(res, a):
    """The one-robot table (for the srs7 the same as before --robot existed)."""
    mj, ft = res["mujoco"], res["forcetrack"]
    mj_nstep, mj_loop, mj_slide = (mj["us_per_step_nstep"], mj["us_per_step_python_loop"],
                                   mj["us_per_step_sliding"])
    ft_full, ft_phys, ft_mid = ft["us_per_step"], ft["physics_us"], ft["breakdown_us"]
    rows = []
    if mj_nstep is not None:
        rows.append((f"MuJoCo mj_step(m, d, nstep={a.steps}), pressing", mj_nstep))
    rows.append(("MuJoCo mj_step(m, d) in a Python loop, pressing", mj_loop))
    how = f"nstep={CONTROL_PERIOD_STEPS}" if mj["nstep_available"] else "Python loop"
    rows.append((f"MuJoCo sliding, ctrl every 2 ms ({how})", mj_slide))
    print()
    on = f" on the {res['robot']}" if "robot" in res else ""
    print(f"µs per 1 ms step{on}, median of {a.repeats} (MuJoCo and forcetrack runs alternated)")
    print(f"  {'':48s} {'µs/step':>8s}  {'ft full/this':>12s}  {'ft physics/this':>15s}")
    for name, us in rows:
        print(f"  {name:48s} {us:8.2f}  {ft_full / us:11.1f}x  {ft_phys / us:14.1f}x")
    print(f"  {'forcetrack bench, full closed loop':48s} {ft_full:8.2f}")
    print(f"  {'forcetrack, its physics part':48s} {ft_phys:8.2f}")
    print()
    print(
        "forcetrack breakdown, µs/step (median run): "
        + ", ".join(f"{k} {v:.2f}" for k, v in ft_mid.items())
    )
    bare = f"mj_step(nstep={a.steps})" if mj_nstep is not None else "mj_step (Python loop)"
    print(f"forcetrack full closed loop / MuJoCo bare {bare}: {res['ratios']['full_over_mj_step']:.1f}x")
    print(f"forcetrack physics part     / MuJoCo bare {bare}: {res['ratios']['physics_over_mj_step']:.1f}x")
    if "robot" in res:
        print(f"({NOISE_NOTE})")


def print_all(results, a):
    """One table, a row per robot, with the ratios forcetrack / MuJoCo per robot."""
    bare = f"nstep={a.steps}" if results[0]["mujoco"]["nstep_available"] else "Python loop"
    print()
    print(f"µs per 1 ms step, median of {a.repeats}; MuJoCo bare mj_step ({bare}), pressing "
          "still and sliding; forcetrack bench, full closed loop and its physics part")
    print(f"  {'robot':6s} {'MJ bare':>8s} {'MJ loop':>8s} {'MJ slide':>8s} {'ft full':>8s} "
          f"{'ft phys':>8s}  {'full/bare':>9s}  {'phys/bare':>9s}  {'full/slide':>10s}")
    for res in results:
        mj, ft, r = res["mujoco"], res["forcetrack"], res["ratios"]
        bare_us = mj["us_per_step_nstep"] if mj["nstep_available"] else mj["us_per_step_python_loop"]
        print(f"  {res['robot']:6s} {bare_us:8.2f} {mj['us_per_step_python_loop']:8.2f} "
              f"{mj['us_per_step_sliding']:8.2f} {ft['us_per_step']:8.2f} {ft['physics_us']:8.2f}  "
              f"{r['full_over_mj_step']:8.2f}x  {r['physics_over_mj_step']:8.2f}x  "
              f"{r['full_over_mj_sliding']:9.2f}x")
    print()
    for res in results:
        m = res["mujoco"]["model"]
        print(f"  {res['robot']}: MuJoCo pressing |F| {m['contact_force_n']:.1f} N, forcetrack "
              f"{os.path.basename(res['forcetrack']['scenario'])}; breakdown (median run): "
              + ", ".join(f"{k} {v:.2f}" for k, v in res["forcetrack"]["breakdown_us"].items()))
    print(f"\n({NOISE_NOTE}: the robots' runs interleaved too, MuJoCo then forcetrack, robot "
          "after robot, in each repeat)")


def main():
    a = parse_args()
    binary = a.forcetrack
    find_binary(binary, a.scenario)
    log = (lambda *x: None) if a.json else (lambda *x: print(*x, flush=True))
    with tempfile.TemporaryDirectory(prefix="mujoco-compare-") as tmp:
        ctxs = [prepare(r, a, binary, log) for r in pick_robots(a, tmp)]
        run_repeats(ctxs, a, binary, log)
    results = [summarize(c, a, binary) for c in ctxs]
    if a.robot != "all":
        if a.json:
            print(json.dumps(results[0], indent=2))
        else:
            print_one(results[0], a)
        return
    results = [{"robot": c["robot"]["label"], **{k: v for k, v in res.items() if k not in
                ("robot", "mujoco_version", "statistic")}} for c, res in zip(ctxs, results)]
    if a.json:
        print(json.dumps({
            "mujoco_version": mujoco.__version__,
            "statistic": f"median of {a.repeats} repeats, MuJoCo and forcetrack alternated, "
                         "robot after robot, in one invocation (a noisy host)",
            "robots": results,
        }, indent=2))
    else:
        print_all(results, a)


if __name__ == "__main__":
    main()
