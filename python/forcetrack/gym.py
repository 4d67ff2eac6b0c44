"""A gymnasium environment over :class:`forcetrack.Sim`: learn a force-tracking policy.

``ForceTrackingEnv(scenario, action="stiffness")`` — the action sets, every control period,
the force axis's target stiffness and damping around the scenario's values on a log scale
(robosuite's ``variable_kp`` impedance mode): ``k0 = k0_nominal · r**a[0]``, ``b =
b_nominal · r**a[1]`` for ``a`` in ``[-1, 1]²`` and ``r = stiffness_range``; the built-in
force-tracking law runs with them. ``action="offset"`` — the action is the offset ``x_dc`` on
the force axis itself, ``x_dc = x_dc0 + offset_scale · a[0]`` (``x_dc0`` the offset at which a
linear wall of the initial stiffness gives ``f_d`` from the start pose), the motion axes held
on their desired path: the policy is the force controller.

Observation (float32): ``[e_f / f_d, ė_f · 0.01 s / f_d, depth / 1 mm, v_x / 0.1 m/s, v_y /
0.1 m/s]`` — the force error, its rate, the penetration (a proxy of the contact's state), the
tool's velocity along the force axis and the motion axis (differences over the period).
Each entry is clipped to ±1e4. Reward: ``−|e_f| − action_penalty · |a|²`` (N).
``terminated`` on a watchdog stop or on contact lost (``f ≤ 0`` after contact was made);
``truncated`` at the scenario's end.
"""

from __future__ import annotations

import math
import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ._forcetrack import Sim

__all__ = ["ForceTrackingEnv"]

_RATE_SCALE_S = 0.01
_DEPTH_SCALE_M = 1e-3
_SPEED_SCALE_M_PER_S = 0.1
_OBS_BOUND = 1e4


class ForceTrackingEnv(gym.Env):
    """Force tracking against a wall, one control period per step (see the module's doc).

    Args:
        scenario: a scenario file (or TOML text), as for :class:`forcetrack.Sim`.
        action: ``"stiffness"`` (a per-period force-axis stiffness and damping) or ``"offset"``
            (the force axis's offset ``x_dc`` directly).
        overrides: dotted-key overrides of the scenario, as for :func:`forcetrack.run`.
        duration: simulate only the first seconds of the scenario (an episode's length).
        stiffness_range: ``r`` of the log scale of the stiffness action (> 1).
        offset_scale: metres of offset per unit of the offset action.
        action_penalty: weight of ``|a|²`` in the reward (N per unit action squared).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        scenario: str | os.PathLike[str],
        action: str = "stiffness",
        *,
        overrides: dict[str, Any] | None = None,
        duration: float | None = None,
        stiffness_range: float = 4.0,
        offset_scale: float = 0.005,
        action_penalty: float = 0.01,
    ) -> None:
        if action not in ("stiffness", "offset"):
            raise ValueError(f"action: 'stiffness' or 'offset', got {action!r}")
        if not stiffness_range > 1.0:
            raise ValueError(f"stiffness_range: > 1, got {stiffness_range}")
        if not offset_scale > 0.0:
            raise ValueError(f"offset_scale: > 0, got {offset_scale}")
        self.render_mode = None
        self.mode = action
        self.sim = Sim(scenario, overrides, duration=duration)
        self.stiffness_range = float(stiffness_range)
        self.offset_scale = float(offset_scale)
        self.action_penalty = float(action_penalty)
        mass, damping, stiffness = self.sim.force_impedance
        self.nominal_damping = damping
        self.nominal_stiffness = stiffness
        n = 2 if action == "stiffness" else 1
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        self.observation_space = spaces.Box(-_OBS_BOUND, _OBS_BOUND, shape=(5,), dtype=np.float32)
        self._offset0 = 0.0
        self._previous: dict[str, Any] = self.sim.obs
        self._had_contact = False

    def _observe(self, obs: dict[str, Any]) -> np.ndarray:
        """The float32 observation from the simulator's, against the previous one."""
        f_d = max(abs(self.sim.desired_force), 1e-9)
        period = self.sim.control_period
        e, e0 = obs["force_error"], self._previous["force_error"]
        v = (obs["tool_position"] - self._previous["tool_position"]) / period
        values = np.array(
            [
                e / f_d,
                (e - e0) / period * _RATE_SCALE_S / f_d,
                obs["depth"] / _DEPTH_SCALE_M,
                v[0] / _SPEED_SCALE_M_PER_S,
                v[1] / _SPEED_SCALE_M_PER_S,
            ],
            dtype=np.float64,
        )
        return np.clip(values, -_OBS_BOUND, _OBS_BOUND).astype(np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """A new episode at ``t = 0``; ``seed`` makes it (its sensor noise) reproducible."""
        super().reset(seed=seed)
        sensor_seed = int(self.np_random.integers(0, 2**63 - 1))
        obs = self.sim.reset(seed=sensor_seed)
        self._previous = obs
        self._had_contact = False
        k_e = obs["wall_stiffness"]
        gap = obs["desired_position"][0] - obs["tool_position"][0]
        self._offset0 = float(gap - (self.sim.desired_force / k_e if k_e > 0 else 0.0))
        return self._observe(obs), {"time": obs["time"], "sensor_seed": sensor_seed}

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control period under ``action``."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action: shape {self.action_space.shape}, got {a.shape}")
        if self.mode == "stiffness":
            r = self.stiffness_range
            self.sim.set_force_impedance(
                self.nominal_stiffness * r ** float(a[0]),
                self.nominal_damping * r ** float(a[1]),
            )
            obs = self.sim.step()
        else:
            x_dc = self._offset0 + self.offset_scale * float(a[0])
            obs = self.sim.step(offset=[x_dc, 0.0, 0.0])
        observation = self._observe(obs)
        self._previous = obs
        force = float(obs["force"][0])
        if force > 0.0:
            self._had_contact = True
        stopped = bool(self.sim.done and not self.sim.complete)
        lost = bool(self._had_contact and force <= 0.0)
        terminated = stopped or lost
        truncated = bool(self.sim.complete)
        reward = -abs(float(obs["force_error"])) - self.action_penalty * float(a @ a)
        if not math.isfinite(reward):
            reward = -1e6
            terminated = True
        info = {
            "time": obs["time"],
            "force": force,
            "k": None if math.isnan(obs["k"]) else obs["k"],
            "stop_reason": self.sim.stop_reason,
            "contact_lost": lost,
        }
        return observation, reward, bool(terminated), truncated, info
