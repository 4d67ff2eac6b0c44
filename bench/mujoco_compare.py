#!/usr/bin/env python3
"""Times forcetrack's closed-loop step against MuJoCo's bare `mj_step` on a comparable arm.

Both run in one invocation, their repeats alternating (MuJoCo, forcetrack, MuJoCo, ...) so
that machine noise hits both alike. Prints a table (or, with --json, a JSON object) of
µs per step and the ratios forcetrack / MuJoCo.

The MuJoCo model mirrors the fig06 set-up: forcetrack's own `assets/robots/srs7.urdf` loaded by
MuJoCo's URDF compiler, its root at world (-0.35, 0, 0); a position actuator on every hinge
(kp = motor stiffness, 1e6 N·m/rad by default); gravity compensation; a 10 mm sphere on
`tool_tip` (the tool ball) as the only colliding arm geom; a frictionless box wall whose face is
the plane x = 0.4 m, with a contact stiffness calibrated to k_e = 1e4 N/m; 1 ms steps. The arm
starts in forcetrack's initial configuration for fig06 (`forcetrack check ... --json`), with
the ball pressed 5 mm into the wall (about 50 N, fig06's desired force).

See bench/README.md for what the comparison does and does not mean. Not part of the tests.

Usage: python3 bench/mujoco_compare.py [--scenario FILE] [--forcetrack BIN] [--json]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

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
DEFAULT_SCENARIO = POSE_SCENARIO
DEFAULT_FORCETRACK = os.path.join(REPO, "target", "release", "forcetrack")

BASE_XYZ = (-0.35, 0.0, 0.0)  # fig06 [robot] base_xyz
TOOL_LINK = "tool_tip"  # fig06 [tool] link
BALL_RADIUS = 0.01  # fig06 [tool] radius [m]
WALL_X = 0.4  # flat.toml: the plane x = 0.4 m, normal -x
WALL_CENTER_YZ = (0.0, 0.5)  # flat.toml: centred at z = 0.5 m ...
WALL_HALF_YZ = (0.15, 0.4)  # ... 0.3 m across (y), 0.8 m along the motion (z)
WALL_HALF_THICKNESS = 0.05
WALL_STIFFNESS = 1e4  # flat.toml k_e [N/m]
PRESS_DEPTH = 0.005  # 5 mm into the wall: k_e * depth = 50 N = fig06's desired force
DT = 1e-3  # fig06 physics_dt [s]
CONTACT_IMP = 0.95  # constant solimp impedance (any value in (0, 1) works with the calibration)
WARMUP_STEPS = 2000
CONTROL_PERIOD_STEPS = 2  # fig06 control_period = 2 ms: the sliding run sets ctrl every 2 steps
SLIDE_AMPLITUDE = 0.2  # the sliding run: ball z = z0 + A·(1 - cos(2π t / T)), up to 0.4 m ...
SLIDE_PERIOD = 16.0  # ... [s]: peak speed 7.9 cm/s (fig06: 0.4 m in 8 s, peak 9.4 cm/s)


def median(xs):
    return statistics.median(xs)


# ---------------------------------------------------------------------------------------------
# forcetrack side


def run_forcetrack(binary, args):
    try:
        p = subprocess.run([binary] + args, capture_output=True, text=True, check=False)
    except FileNotFoundError:
        # The binary can vanish for a moment while cargo relinks it.
        time.sleep(2.0)
        p = subprocess.run([binary] + args, capture_output=True, text=True, check=False)
    if p.returncode != 0:
        sys.exit(
            f"mujoco_compare: `{binary} {' '.join(args)}` failed (exit {p.returncode}):\n"
            f"{p.stderr.strip()}"
        )
    try:
        return json.loads(p.stdout)
    except json.JSONDecodeError:
        sys.exit(f"mujoco_compare: `{binary} {' '.join(args)}` printed no JSON:\n{p.stdout}")


def forcetrack_bench(binary, scenario):
    out = run_forcetrack(binary, ["bench", scenario, "--json"])
    return {
        "us_per_step": float(out["us_per_step"]),
        "breakdown_us": {k: float(v) for k, v in out.get("breakdown_us", {}).items()},
        "physics_steps": out.get("physics_steps"),
        "scenario": out.get("scenario"),
    }


# ---------------------------------------------------------------------------------------------
# MuJoCo side


def build_model(kp, q0):
    """The srs7 arm from its URDF, with actuators, the tool ball and the wall added via MjSpec.

    Returns (model, data, info); `data` is settled in the pressing pose.
    """
    spec = mujoco.MjSpec.from_file(URDF)
    # MuJoCo's URDF compiler needs no tweaks for srs7 (primitives only). Its URDF defaults:
    # discardvisual on (visual-only geoms dropped), fusestatic on (the massless/fixed-joint
    # bodies base_link, ft_sensor, tool, tool_tip are merged into their parents at compile
    # time; geoms move with them, so we name the ball geom and address it by name).
    spec.option.timestep = DT
    # Explicit Euler cannot hold kp = 1e6 at 1 ms on this arm (the flange roll's inertia is
    # 7.8e-4 kg·m²: omega·dt ≈ 36); implicitfast integrates the actuator damping implicitly.
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.body("base_link").pos = list(BASE_XYZ)  # the URDF root hangs off the world body
    for body in spec.bodies:
        body.gravcomp = 1.0  # forcetrack compensates gravity every step

    # Only the tool ball collides (forcetrack's default: no link colliders, no self-collisions).
    for geom in spec.geoms:
        geom.contype = 0
        geom.conaffinity = 0
    tip = spec.body(TOOL_LINK)
    ball = next((g for g in tip.geoms if g.type == mujoco.mjtGeom.mjGEOM_SPHERE), None)
    if ball is None:  # srs7's URDF already has this collision sphere; add it if a copy lacks it
        ball = tip.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE)
    ball.name = "tool_ball"
    ball.size = [BALL_RADIUS, 0, 0]
    ball.contype = 1
    ball.conaffinity = 1
    ball.condim = 1  # frictionless, as flat.toml

    wall = spec.worldbody.add_geom(
        name="wall",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[WALL_HALF_THICKNESS, WALL_HALF_YZ[0], WALL_HALF_YZ[1]],
        pos=[WALL_X + WALL_HALF_THICKNESS, WALL_CENTER_YZ[0], WALL_CENTER_YZ[1]],
    )
    wall.contype = 1
    wall.conaffinity = 1
    wall.condim = 1
    wall.priority = 1  # the wall's solref/solimp win over the ball's (no mixing)
    # Constant impedance; the direct-mode stiffness is calibrated below to k_e in N/m.
    wall.solimp = [CONTACT_IMP, CONTACT_IMP, 0.001, 0.5, 2.0]
    wall.solref = [-1.0, 0.0]

    hinges = [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_HINGE]
    for j in hinges:
        act = spec.add_actuator(name=j.name, target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, kv=0.0)  # kv is set per joint once M(q0) is known
    # The URDF efforts already arrive as the joints' actuatorfrcrange (actuator torque clamp),
    # like forcetrack's motor_max_force.

    m = spec.compile()
    d = mujoco.MjData(m)
    if m.nu != len(q0) or m.nq != len(q0):
        sys.exit(f"mujoco_compare: {m.nq} joints in MuJoCo, {len(q0)} in forcetrack's pose")

    # Joint damping: forcetrack's default, critical per joint 2·sqrt(k·M_ii(q0)) ...
    d.qpos[:] = q0
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    kv_critical = 2.0 * np.sqrt(kp * np.diag(M))
    # ... but at least kp·dt: with a force-like (explicit) stiffness and implicit damping the
    # step is stable for kv > kp·dt/2 whatever the inertia; critical damping alone diverges on
    # the light wrist joints.
    kv = np.maximum(kv_critical, kp * DT)
    m.actuator_biasprm[:, 2] = -kv

    ball_id = m.geom("tool_ball").id
    wall_id = m.geom("wall").id
    ball_x0 = float(d.geom_xpos[ball_id][0])
    # Press the ball PRESS_DEPTH into the wall: q = q0 + J⁺·(depth, 0, 0), held by the motors.
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacGeom(m, d, jac, None, ball_id)
    q_press = q0 + np.linalg.pinv(jac) @ np.array([PRESS_DEPTH, 0.0, 0.0])
    d.qpos[:] = q_press
    d.ctrl[:] = q_press
    mujoco.mj_forward(m, d)
    if d.ncon == 0:
        sys.exit("mujoco_compare: the tool ball does not touch the wall in the start pose")
    # MuJoCo's soft contact at rest (J·qacc = 0) pushes f = -aref/R, with aref = -k·imp·dist
    # and, for a direct-mode solref (-K, -B), k = K/dmax² (here imp = dmax): f = K·depth/(imp·R).
    # Choose K so that the wall behaves as k_e N/m.
    row = int(d.contact[0].efc_address)
    k_direct = WALL_STIFFNESS * float(d.efc_R[row]) * CONTACT_IMP
    m.geom_solref[wall_id] = [-k_direct, 0.0]  # no wall damping, as flat.toml

    mujoco.mj_forward(m, d)
    for _ in range(WARMUP_STEPS):
        mujoco.mj_step(m, d)
    ncon, force = contact_force(m, d)
    if ncon == 0:
        sys.exit("mujoco_compare: the tool ball lost the wall while settling")
    info = {
        "integrator": "implicitfast",
        "timestep_s": m.opt.timestep,
        "kp_n_m_per_rad": kp,
        "kv_n_m_s_per_rad": [round(float(x), 3) for x in kv],
        "kv_critical_n_m_s_per_rad": [round(float(x), 3) for x in kv_critical],
        "nq": int(m.nq),
        "nbody": int(m.nbody),
        "ngeom": int(m.ngeom),
        "ball_x_at_q0_m": ball_x0,
        "contact_solref_direct": [-k_direct, 0.0],
        "contacts": ncon,
        "contact_force_n": force,
        "penetration_mm": -1e3 * float(min(d.contact[i].dist for i in range(d.ncon))),
        "max_joint_speed_rad_s": float(np.abs(d.qvel).max()),  # ~0: settled, not diverging
    }
    info["slide"] = make_slide(m, d, q_press)
    return m, d, info


def make_slide(m, d, q_press):
    """Joint targets that slide the pressed ball up and down the wall (for the sliding run).

    A static press lets MuJoCo's warm-started solver finish in 0 iterations; sliding keeps it
    working. Targets come from position IK of the ball centre at 2.5 mm spacing in z,
    interpolated per control period.
    """
    ball_id = m.geom("tool_ball").id
    scratch = mujoco.MjData(m)
    scratch.qpos[:] = q_press
    mujoco.mj_kinematics(m, scratch)
    x0, y0, z0 = (float(v) for v in scratch.geom_xpos[ball_id])
    zs = z0 + np.linspace(0.0, 2.0 * SLIDE_AMPLITUDE, 161)
    qs = np.zeros((len(zs), m.nq))
    q = q_press.copy()
    jac = np.zeros((3, m.nv))
    for i, z in enumerate(zs):
        goal = np.array([x0, y0, z])
        for _ in range(20):
            scratch.qpos[:] = q
            mujoco.mj_kinematics(m, scratch)
            err = goal - scratch.geom_xpos[ball_id]
            if np.linalg.norm(err) < 1e-9:
                break
            mujoco.mj_comPos(m, scratch)  # mj_jac* needs it: after mj_kinematics alone J = 0
            mujoco.mj_jacGeom(m, scratch, jac, None, ball_id)
            q = q + np.linalg.pinv(jac) @ err
        qs[i] = q
    return {"z0": z0, "zs": zs, "qs": qs}


def slide_targets(m, slide, n_chunks):
    """The ctrl of each control period along the slide.

    A position actuator pushes kp·(ctrl − q) − kv·q̇; with ctrl = q* + (kv/kp)·q̇* that is
    kp·(q* − q) + kv·(q̇* − q̇), a motor with a velocity target like forcetrack's (Rapier's
    set_motor(target_pos, target_vel, k, d)). Without it the heavy joint damping drags against
    the motion and the arm lags and leaves the wall.
    """
    period = CONTROL_PERIOD_STEPS * DT
    t = (np.arange(n_chunks) + 1) * period
    z = slide["z0"] + SLIDE_AMPLITUDE * (1.0 - np.cos(2.0 * np.pi * t / SLIDE_PERIOD))
    qs = slide["qs"]
    q = np.stack([np.interp(z, slide["zs"], qs[:, j]) for j in range(qs.shape[1])], axis=1)
    qdot = np.gradient(q, period, axis=0) if n_chunks > 1 else np.zeros_like(q)
    kp = m.actuator_gainprm[:, 0]
    kv = -m.actuator_biasprm[:, 2]
    return q + (kv / kp)[None, :] * qdot


def contact_force(m, d):
    f6 = np.zeros(6)
    total = np.zeros(3)
    for i in range(d.ncon):
        mujoco.mj_contactForce(m, d, i, f6)
        frame = d.contact[i].frame.reshape(3, 3)  # rows: the contact frame's axes in world
        total += frame.T @ f6[:3]
    return int(d.ncon), float(np.linalg.norm(total))


def has_nstep():
    """Whether this mujoco's mj_step takes `nstep` (it does in 4.x)."""
    try:
        m = mujoco.MjModel.from_xml_string("<mujoco/>")
        mujoco.mj_step(m, mujoco.MjData(m), nstep=2)
        return True
    except TypeError:
        return False


class MujocoTimer:
    def __init__(self, m, d, steps, slide):
        self.m, self.d, self.steps = m, d, steps
        self.what = mujoco.mjtState.mjSTATE_INTEGRATION
        self.state = np.zeros(mujoco.mj_stateSize(m, self.what))
        mujoco.mj_getState(m, d, self.state, self.what)
        self.ctrl0 = d.ctrl.copy()
        self.nstep = has_nstep()
        self.chunks = steps // CONTROL_PERIOD_STEPS
        self.targets = np.ascontiguousarray(slide_targets(m, slide, self.chunks))
        self.slide_check = self._dry_slide()

    def _dry_slide(self):
        """Runs the sliding trajectory once, untimed: the contact must hold all along."""
        m, d = self.m, self.d
        self._reset()
        ncon_min, forces, zs = 10**9, [], []
        for k, target in enumerate(self.targets):
            d.ctrl[:] = target
            for _ in range(CONTROL_PERIOD_STEPS):
                mujoco.mj_step(m, d)
            ncon_min = min(ncon_min, d.ncon)
            if k % 50 == 0:
                forces.append(contact_force(m, d)[1])
                zs.append(float(d.geom_xpos[m.geom("tool_ball").id][2]))
        if ncon_min == 0:
            sys.exit("mujoco_compare: the sliding ball lost the wall")
        return {
            "min_contacts": int(ncon_min),
            "force_n_min": min(forces),
            "force_n_max": max(forces),
            "ball_z_range_m": [min(zs), max(zs)],
        }

    def _reset(self):
        mujoco.mj_setState(self.m, self.d, self.state, self.what)
        self.d.ctrl[:] = self.ctrl0
        mujoco.mj_forward(self.m, self.d)

    def _check(self, what):
        ncon, force = contact_force(self.m, self.d)
        if ncon == 0:
            sys.exit(f"mujoco_compare: contact lost during the {what} run")
        return ncon, force

    def repeat(self):
        m, d, n = self.m, self.d, self.steps
        out = {}
        if self.nstep:
            self._reset()
            t = time.perf_counter()
            mujoco.mj_step(m, d, nstep=n)
            out["nstep_us"] = (time.perf_counter() - t) / n * 1e6
            self._check("nstep")
        self._reset()
        step = mujoco.mj_step
        t = time.perf_counter()
        for _ in range(n):
            step(m, d)
        out["loop_us"] = (time.perf_counter() - t) / n * 1e6
        out["contacts"], out["force_n"] = self._check("python-loop")

        self._reset()
        targets, chunk = self.targets, CONTROL_PERIOD_STEPS
        ctrl = d.ctrl
        t = time.perf_counter()
        if self.nstep:
            for target in targets:
                ctrl[:] = target
                step(m, d, nstep=chunk)
        else:
            for target in targets:
                ctrl[:] = target
                for _ in range(chunk):
                    step(m, d)
        out["slide_us"] = (time.perf_counter() - t) / (len(targets) * chunk) * 1e6
        self._check("sliding")
        d.ctrl[:] = self.ctrl0
        return out


# ---------------------------------------------------------------------------------------------


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--scenario",
        default=DEFAULT_SCENARIO,
        help="scenario forcetrack benchmarks (default: assets/scenarios/fig06.toml)",
    )
    ap.add_argument(
        "--forcetrack",
        default=DEFAULT_FORCETRACK,
        help="forcetrack binary (default: target/release/forcetrack)",
    )
    ap.add_argument("--steps", type=int, default=20000, help="MuJoCo steps per repeat (20000)")
    ap.add_argument("--repeats", type=int, default=3, help="repeats of each side (3)")
    ap.add_argument(
        "--kp", type=float, default=1e6, help="MuJoCo actuator kp [N·m/rad] (default 1e6)"
    )
    ap.add_argument("--json", action="store_true", help="print a JSON object instead")
    a = ap.parse_args()

    binary = a.forcetrack
    if not os.path.isfile(binary):
        time.sleep(2.0)  # cargo may be relinking it
    if not os.path.isfile(binary):
        sys.exit(
            f"mujoco_compare: no forcetrack binary at {binary}: "
            "run `cargo build --release` in the repository root (or pass --forcetrack)"
        )
    if not os.path.isfile(a.scenario):
        sys.exit(f"mujoco_compare: no scenario file {a.scenario}")

    check = run_forcetrack(binary, ["check", POSE_SCENARIO, "--json"])
    q0 = np.array(check["initial_configuration_rad"], dtype=float)

    log = (lambda *x: None) if a.json else (lambda *x: print(*x, flush=True))
    log(f"MuJoCo {mujoco.__version__}: building srs7 from {os.path.relpath(URDF)} ...")
    m, d, info = build_model(a.kp, q0)
    log(
        f"  pressing the wall: {info['contacts']} contact(s), |F| = {info['contact_force_n']:.1f} N,"
        f" penetration {info['penetration_mm']:.2f} mm (target 50 N at 5 mm)"
    )
    timer = MujocoTimer(m, d, a.steps, info.pop("slide"))
    sc = timer.slide_check
    log(
        f"  sliding run: ball z {sc['ball_z_range_m'][0]:.3f} to {sc['ball_z_range_m'][1]:.3f} m,"
        f" |F| {sc['force_n_min']:.1f} to {sc['force_n_max']:.1f} N, contact held"
    )
    if not timer.nstep:
        log("  this mujoco's mj_step has no nstep argument: timing the Python loop only")

    mj_runs, ft_runs = [], []
    for r in range(a.repeats):
        log(f"repeat {r + 1}/{a.repeats}: MuJoCo ({a.steps} steps) ...")
        mj_runs.append(timer.repeat())
        log(f"repeat {r + 1}/{a.repeats}: forcetrack bench {os.path.relpath(a.scenario)} ...")
        ft_runs.append(forcetrack_bench(binary, a.scenario))

    mj_loop = median([x["loop_us"] for x in mj_runs])
    mj_nstep = median([x["nstep_us"] for x in mj_runs]) if timer.nstep else None
    mj_slide = median([x["slide_us"] for x in mj_runs])
    mj_bare = mj_nstep if mj_nstep is not None else mj_loop
    ft_full = median([x["us_per_step"] for x in ft_runs])
    ft_phys = median([x["breakdown_us"].get("physics", float("nan")) for x in ft_runs])
    # The breakdown of the run whose total is the median (the parts of one run add up).
    breakdown = sorted(ft_runs, key=lambda x: x["us_per_step"])[len(ft_runs) // 2]["breakdown_us"]

    result = {
        "mujoco_version": mujoco.__version__,
        "statistic": f"median of {a.repeats} repeats, MuJoCo and forcetrack alternated",
        "mujoco": {
            "model": info,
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
            "scenario": a.scenario,
            "us_per_step": ft_full,
            "physics_us": ft_phys,
            "breakdown_us": breakdown,
            "runs": ft_runs,
        },
        "ratios": {
            "full_over_mj_step": ft_full / mj_bare,
            "physics_over_mj_step": ft_phys / mj_bare,
            "full_over_mj_python_loop": ft_full / mj_loop,
            "full_over_mj_sliding": ft_full / mj_slide,
            "physics_over_mj_sliding": ft_phys / mj_slide,
        },
    }
    if a.json:
        print(json.dumps(result, indent=2))
        return

    rows = []
    if mj_nstep is not None:
        rows.append((f"MuJoCo mj_step(m, d, nstep={a.steps}), pressing", mj_nstep))
    rows.append(("MuJoCo mj_step(m, d) Python loop, pressing", mj_loop))
    chunk = f"nstep={CONTROL_PERIOD_STEPS}" if timer.nstep else "Python loop"
    rows.append((f"MuJoCo sliding, ctrl every 2 ms ({chunk})", mj_slide))
    print()
    print(f"µs per 1 ms step, median of {a.repeats} (MuJoCo and forcetrack runs alternated)")
    print(f"  {'':46s} {'µs/step':>8s}  {'ft full / this':>14s}  {'ft physics / this':>17s}")
    for name, us in rows:
        print(f"  {name:46s} {us:8.2f}  {ft_full / us:13.1f}x  {ft_phys / us:16.1f}x")
    print(f"  {'forcetrack bench, full closed loop':46s} {ft_full:8.2f}")
    print(f"  {'forcetrack, physics part only':46s} {ft_phys:8.2f}")
    print()
    print(
        "forcetrack breakdown (µs/step, median run): "
        + ", ".join(f"{k} {v:.2f}" for k, v in breakdown.items())
    )
    bare = f"mj_step (nstep={a.steps})" if mj_nstep is not None else "mj_step (Python loop)"
    print(f"forcetrack full closed loop / MuJoCo bare {bare}: {ft_full / mj_bare:.1f}x")
    print(f"forcetrack physics part     / MuJoCo bare {bare}: {ft_phys / mj_bare:.1f}x")


if __name__ == "__main__":
    main()
