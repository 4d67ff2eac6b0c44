"""gymnasium environments over :class:`forcetrack.Sim` and :class:`forcetrack.VecSim`.

Registered on ``import forcetrack`` (when gymnasium is installed) as
``"forcetrack/ForceTracking-v0"``: ``gymnasium.make("forcetrack/ForceTracking-v0")`` gives a
:class:`ForceTrackingEnv` on the bundled scenario (``forcetrack/scenarios/force_tracking.toml``,
the paper's Fig. 6: a flat wall, ``f_d = 50 N``), ``gymnasium.make_vec(...,
num_envs=N)`` a :class:`ForceTrackingVectorEnv` stepping the N runs in Rust threads
(``vectorization_mode="vector_entry_point"``, the default for this id). Keyword arguments
(``scenario``, ``action``, ``overrides``, ``duration``, …) pass through.

``action="stiffness"`` — the action sets, every control period, the force axis's target
stiffness and damping around the scenario's values on a log scale (robosuite's
``variable_kp`` impedance mode): ``k0 = k0_nominal · r**a[0]``, ``b = b_nominal · r**a[1]`` for
``a`` in ``[-1, 1]²`` and ``r = stiffness_range``; the built-in force-tracking law runs with
them. ``action="offset"`` — the action is the offset ``x_dc`` on the force axis itself, ``x_dc =
x_dc0 + offset_scale · a[0]`` (``x_dc0`` the offset at which a linear wall of the initial
stiffness gives ``f_d`` from the start pose), the motion axes held on their desired path: the
policy is the force controller.

Observation (float32): ``[e_f / f_d, ė_f · 0.01 s / f_d, depth / 1 mm, v_x / 0.1 m/s, v_y /
0.1 m/s]`` — the force error, its rate, the penetration (a proxy of the contact's state), the
tool's velocity along the force axis and the motion axis (differences over the period), from
the CSV's columns ``e_f_n``, ``depth_m``, ``x_m``, ``y_m``. Each entry is clipped to ±1e4.
Reward: ``−|e_f| − action_penalty · |a|²`` (N). ``terminated`` on a watchdog stop or on contact
lost (``f ≤ 0`` after contact was made); ``truncated`` at the scenario's end.

The vector env auto-resets as gymnasium's default, ``AutoresetMode.NEXT_STEP``: the step after
an env's episode ended resets that env (its observation the new episode's first, reward 0,
not terminated nor truncated) instead of stepping it. Env ``i`` behaves exactly as a
:class:`ForceTrackingEnv` reset with ``seed + i``.
"""

from __future__ import annotations

import math
import os
import pathlib
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ._forcetrack import Model, Sim, VecSim

__all__ = ["DEFAULT_SCENARIO", "ForceTrackingEnv", "ForceTrackingVectorEnv", "ENV_ID"]

ENV_ID = "forcetrack/ForceTracking-v0"
#: The bundled scenario of the registered environment (the paper's Fig. 6).
DEFAULT_SCENARIO = pathlib.Path(__file__).resolve().parent / "scenarios" / "force_tracking.toml"

_RATE_SCALE_S = 0.01
_DEPTH_SCALE_M = 1e-3
_SPEED_SCALE_M_PER_S = 0.1
_OBS_BOUND = 1e4
_SEED_BOUND = 2**63 - 1
#: The CSV columns the observation, the reward and the termination read.
_COLUMNS = ("e_f_n", "depth_m", "x_m", "y_m", "x_d_m", "k_e_n_per_m", "f_n", "k_n_per_m", "t_s")


def model_of(
    scenario: str | os.PathLike[str] | Model | None,
    overrides: dict[str, Any] | None = None,
    duration: float | None = None,
) -> Model:
    """A :class:`Model` from a Model (as is), a path, TOML text, or ``None`` (the bundled one)."""
    if isinstance(scenario, Model):
        if overrides or duration is not None:
            raise ValueError("overrides and duration are the Model's: pass a path, or none")
        return scenario
    if scenario is None:
        scenario = DEFAULT_SCENARIO
    if isinstance(scenario, str) and "\n" in scenario:
        return Model.from_string(scenario, overrides, duration=duration)
    return Model.from_file(scenario, overrides, duration=duration)


def _features(now: np.ndarray, before: np.ndarray, f_d: float, period: float) -> np.ndarray:
    """The float32 observation(s) from the rows' columns `_COLUMNS[:4]` (last axis)."""
    f_d = max(abs(f_d), 1e-9)
    e, e0 = now[..., 0], before[..., 0]
    values = np.stack(
        [
            e / f_d,
            (e - e0) / period * _RATE_SCALE_S / f_d,
            now[..., 1] / _DEPTH_SCALE_M,
            (now[..., 2] - before[..., 2]) / period / _SPEED_SCALE_M_PER_S,
            (now[..., 3] - before[..., 3]) / period / _SPEED_SCALE_M_PER_S,
        ],
        axis=-1,
    )
    return np.clip(values, -_OBS_BOUND, _OBS_BOUND).astype(np.float32)


class _Spec:
    """What both envs share: the model, the spaces, the action's mapping."""

    def __init__(self, model: Model, action: str, stiffness_range: float, offset_scale: float,
                 action_penalty: float) -> None:
        if action not in ("stiffness", "offset"):
            raise ValueError(f"action: 'stiffness' or 'offset', got {action!r}")
        if not stiffness_range > 1.0:
            raise ValueError(f"stiffness_range: > 1, got {stiffness_range}")
        if not offset_scale > 0.0:
            raise ValueError(f"offset_scale: > 0, got {offset_scale}")
        self.model, self.mode = model, action
        self.stiffness_range = float(stiffness_range)
        self.offset_scale = float(offset_scale)
        self.action_penalty = float(action_penalty)
        _, self.nominal_damping, self.nominal_stiffness = model.force_impedance
        self.index = [model.columns.index(c) for c in _COLUMNS]
        n = 2 if action == "stiffness" else 1
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        self.observation_space = spaces.Box(-_OBS_BOUND, _OBS_BOUND, shape=(5,), dtype=np.float32)

    def picked(self, rows: np.ndarray) -> np.ndarray:
        """The `_COLUMNS` of a row (or rows), copied."""
        return rows[..., self.index]

    def offset0(self, picked: np.ndarray) -> np.ndarray:
        """x_dc0: the offset at which the initial wall gives f_d from the start pose."""
        k_e = picked[..., 5]
        gap = picked[..., 4] - picked[..., 2]
        push = np.divide(self.model.desired_force, k_e, out=np.zeros_like(k_e), where=k_e > 0)
        return gap - push

    def impedance(self, a: np.ndarray) -> np.ndarray:
        """(stiffness, damping) of actions `a` (last axis 2)."""
        r = self.stiffness_range
        return np.stack([self.nominal_stiffness * r ** a[..., 0], self.nominal_damping * r ** a[..., 1]], axis=-1)

    def reward(self, picked: np.ndarray, a: np.ndarray) -> np.ndarray:
        return -np.abs(picked[..., 0]) - self.action_penalty * np.sum(a * a, axis=-1)


class ForceTrackingEnv(gym.Env):
    """Force tracking against a wall, one control period per step (see the module's doc).

    Args:
        scenario: a :class:`forcetrack.Model`, a scenario file or TOML text, or ``None``
            (the bundled :data:`DEFAULT_SCENARIO`).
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
        scenario: str | os.PathLike[str] | Model | None = None,
        action: str = "stiffness",
        *,
        overrides: dict[str, Any] | None = None,
        duration: float | None = None,
        stiffness_range: float = 4.0,
        offset_scale: float = 0.005,
        action_penalty: float = 0.01,
    ) -> None:
        model = model_of(scenario, overrides, duration)
        self._spec = _Spec(model, action, stiffness_range, offset_scale, action_penalty)
        self.render_mode = None
        self.mode = action
        self.sim = Sim(model)
        self.action_space = self._spec.action_space
        self.observation_space = self._spec.observation_space
        self._previous = self._spec.picked(self.sim.row)
        self._offset0 = 0.0
        self._had_contact = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """A new episode at ``t = 0``; ``seed`` makes it (its sensor noise) reproducible."""
        super().reset(seed=seed)
        sensor_seed = int(self.np_random.integers(0, _SEED_BOUND))
        self.sim.reset(seed=sensor_seed)
        now = self._spec.picked(self.sim.row)
        self._previous = now
        self._had_contact = False
        self._offset0 = float(self._spec.offset0(now))
        observation = _features(now, now, self.sim.desired_force, self.sim.control_period)
        return observation, {"time": float(now[8]), "sensor_seed": sensor_seed}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control period under ``action``."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action: shape {self.action_space.shape}, got {a.shape}")
        spec = self._spec
        if self.mode == "stiffness":
            stiffness, damping = spec.impedance(a)
            self.sim.set_force_impedance(float(stiffness), float(damping))
            self.sim.step()
        else:
            self.sim.step(offset=[self._offset0 + spec.offset_scale * float(a[0]), 0.0, 0.0])
        now = spec.picked(self.sim.row)
        observation = _features(now, self._previous, self.sim.desired_force, self.sim.control_period)
        self._previous = now
        force = float(now[6])
        if force > 0.0:
            self._had_contact = True
        stopped = bool(self.sim.done and not self.sim.complete)
        lost = bool(self._had_contact and force <= 0.0)
        terminated = stopped or lost
        truncated = bool(self.sim.complete)
        reward = float(spec.reward(now, a))
        if not math.isfinite(reward):
            reward = -1e6
            terminated = True
        k = float(now[7])
        info = {
            "time": float(now[8]),
            "force": force,
            "k": None if math.isnan(k) else k,
            "stop_reason": self.sim.stop_reason,
            "contact_lost": lost,
        }
        return observation, reward, bool(terminated), truncated, info


class ForceTrackingVectorEnv(VectorEnv):
    """``num_envs`` :class:`ForceTrackingEnv` episodes stepped together in Rust threads
    (a :class:`forcetrack.VecSim`), next-step auto-reset (see the module's doc).

    Args:
        num_envs: the number of environments.
        threads: Rust threads per step (0: the machine's cores).
        others: as for :class:`ForceTrackingEnv`.
    """

    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str | os.PathLike[str] | Model | None = None,
        action: str = "stiffness",
        *,
        threads: int = 0,
        overrides: dict[str, Any] | None = None,
        duration: float | None = None,
        stiffness_range: float = 4.0,
        offset_scale: float = 0.005,
        action_penalty: float = 0.01,
    ) -> None:
        model = model_of(scenario, overrides, duration)
        self._spec = _Spec(model, action, stiffness_range, offset_scale, action_penalty)
        self.num_envs = int(num_envs)
        self.render_mode = None
        self.mode = action
        self.vsim = VecSim(model, self.num_envs, threads)
        self.single_action_space = self._spec.action_space
        self.single_observation_space = self._spec.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._rngs = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        self._previous = self._spec.picked(self.vsim.rows)
        self._offset0 = np.zeros(self.num_envs)
        self._had_contact = np.zeros(self.num_envs, dtype=bool)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    def _begin(self, mask: np.ndarray) -> None:
        """Resets the envs of `mask` with their generators' next sensor seeds."""
        seeds = [int(self._rngs[i].integers(0, _SEED_BOUND)) if mask[i] else None for i in range(self.num_envs)]
        self.vsim.reset(seeds=seeds, mask=mask)
        now = self._spec.picked(self.vsim.rows)
        self._previous = np.where(mask[:, None], now, self._previous)
        self._offset0 = np.where(mask, self._spec.offset0(now), self._offset0)
        self._had_contact &= ~mask

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Every env at ``t = 0``; ``seed`` (an int: ``seed + i`` for env ``i``, or one per env)."""
        if seed is None or isinstance(seed, int):
            seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed: {self.num_envs} seeds, got {len(seeds)}")
        if seed is not None:
            # As each env of a SyncVectorEnv: seeded by its own seed, else its generator kept.
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        everyone = np.ones(self.num_envs, dtype=bool)
        self._begin(everyone)
        self._autoreset[:] = False
        now = self._previous
        observation = _features(now, now, self._spec.model.desired_force, self._spec.model.control_period)
        return observation, {"time": now[:, 8].copy(), "_time": everyone.copy()}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One control period of every env (the ended ones reset instead)."""
        spec, n = self._spec, self.num_envs
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(n, -1), -1.0, 1.0)
        if a.shape[1:] != spec.action_space.shape:
            raise ValueError(f"actions: shape ({n}, {spec.action_space.shape[0]}), got {np.shape(actions)}")
        resetting = self._autoreset.copy()
        before = self._previous
        if resetting.any():
            self._begin(resetting)
        stepping = ~resetting
        if self.mode == "stiffness":
            self.vsim.step(impedance=spec.impedance(a), mask=stepping)
        else:
            offsets = np.zeros((n, 3))
            offsets[:, 0] = self._offset0 + spec.offset_scale * a[:, 0]
            self.vsim.step(offsets=offsets, mask=stepping)
        now = spec.picked(self.vsim.rows)
        before = np.where(resetting[:, None], now, before)
        observation = _features(now, before, spec.model.desired_force, spec.model.control_period)
        self._previous = now
        force = now[:, 6]
        self._had_contact |= stepping & (force > 0.0)
        done, complete = self.vsim.done, self.vsim.complete
        lost = stepping & self._had_contact & (force <= 0.0)
        reward = np.where(stepping, spec.reward(now, a), 0.0)
        bad = ~np.isfinite(reward)
        reward[bad] = -1e6
        terminated = stepping & ((done & ~complete) | lost | bad)
        truncated = stepping & complete
        self._autoreset = terminated | truncated
        everyone = np.ones(n, dtype=bool)
        info = {"time": now[:, 8].copy(), "_time": everyone, "force": force.copy(), "_force": everyone.copy(),
                "contact_lost": lost, "_contact_lost": everyone.copy()}
        return observation, reward, terminated, truncated, info
