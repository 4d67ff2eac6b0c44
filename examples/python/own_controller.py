"""Your own force controller in Python: a PI law on the offset x_dc, beside the built-in one.

    python examples/python/own_controller.py [--scenario assets/scenarios/fig06.toml]

1. ``forcetrack.Model`` loads the scenario once, ``forcetrack.Sim(model)`` runs it; after
   ``reset()`` and each ``step()`` the observation is ``sim.data`` (the CSV's column names:
   ``e_f_n``, ``x_d_m``, ``x_m``, …), updated in place;
2. every control period the PI law reads the force error e_f = f_d − f and sets the offset
   on the force axis, ``x_dc = x_dc0 − (k_p·e_f + k_i·∫e_f dt)`` (a deeper compliant target
   pushes harder), handed to ``step(offset=[x_dc, 0, 0])`` — the built-in controller is
   frozen meanwhile, the watchdog still watches;
3. the same scenario with the built-in variable-stiffness law (``step()``);
4. both are compared: the steady error over the last 0.5 s of the first hold and the RMS of
   e_f during the motion.
"""

import argparse
import pathlib

import numpy as np

import forcetrack

ROOT = pathlib.Path(__file__).resolve().parents[2]


def figures(times: np.ndarray, errors: np.ndarray, hold_end: float) -> tuple[float, float]:
    """Mean e_f over [hold_end − 0.5, hold_end) and RMS of e_f after hold_end."""
    steady = errors[(times >= hold_end - 0.5) & (times < hold_end)]
    motion = errors[times >= hold_end]
    rms = float(np.sqrt(np.mean(motion**2))) if motion.size else float("nan")
    return float(np.mean(steady)), rms


def simulate(sim: forcetrack.Sim, controller) -> tuple[np.ndarray, np.ndarray]:
    """Steps `sim` to its end with `controller(sim.data) -> offset or None`."""
    sim.reset()
    obs = sim.data
    times, errors = [], []
    while not sim.done:
        sim.step(offset=controller(obs))
        times.append(float(obs["t_s"]))
        errors.append(float(obs["e_f_n"]))
    if not sim.complete:
        raise SystemExit(f"{sim.name}: stopped: {sim.stop_reason}")
    return np.array(times), np.array(errors)


class PiForce:
    """x_dc = x_dc0 − (k_p·e + k_i·∫e): for a wall of stiffness k_e the loop gains are
    k_e·k_p and k_e·k_i·T per period (0.3 and 0.2 here for k_e = 1e4 N/m, T = 2 ms)."""

    def __init__(self, period: float, kp: float = 3e-5, ki: float = 0.01) -> None:
        self.period, self.kp, self.ki = period, kp, ki
        self.integral = 0.0
        self.x0: float | None = None

    def __call__(self, obs) -> list[float]:
        if self.x0 is None:
            # Start where the tool is: the compliant target at the tool, no push.
            self.x0 = float(obs["x_d_m"] - obs["x_m"])
        e = float(obs["e_f_n"])
        self.integral += e * self.period
        return [self.x0 - (self.kp * e + self.ki * self.integral), 0.0, 0.0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=str(ROOT / "assets/scenarios/fig06.toml"))
    parser.add_argument("--duration", type=float, default=None, help="simulate only SECONDS")
    parser.add_argument("--motion-start", type=float, default=1.0, help="end of the first hold [s]")
    args = parser.parse_args()

    model = forcetrack.Model.from_file(args.scenario, duration=args.duration)
    builtin = forcetrack.Sim(model)
    t, e = simulate(builtin, lambda obs: None)
    ss_b, rms_b = figures(t, e, args.motion_start)

    own = forcetrack.Sim(model)
    t, e = simulate(own, PiForce(own.control_period))
    ss_p, rms_p = figures(t, e, args.motion_start)

    print(f"{builtin.name}, f_d = {builtin.desired_force} N, {builtin.duration} s")
    print(f"{'law':<14} {'steady e_f [N]':>16} {'motion RMS e_f [N]':>20}")
    print(f"{'built-in':<14} {ss_b:>16.3e} {rms_b:>20.3e}")
    print(f"{'PI (Python)':<14} {ss_p:>16.3e} {rms_p:>20.3e}")


if __name__ == "__main__":
    main()
