"""forcetrack.gym: the environment passes gymnasium's checker and behaves."""

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

from forcetrack.gym import ForceTrackingEnv  # noqa: E402


@pytest.fixture(autouse=True)
def _cwd(root, monkeypatch):
    monkeypatch.chdir(root)


@pytest.mark.parametrize("action", ["stiffness", "offset"])
def test_check_env(action):
    env = ForceTrackingEnv("assets/scenarios/fig06.toml", action=action, duration=0.2)
    check_env(env, skip_render_check=True)


def test_nominal_action_tracks_the_force():
    env = ForceTrackingEnv("assets/scenarios/fig06.toml", duration=0.5)
    obs, _ = env.reset(seed=1)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        total += reward
        steps += 1
        if terminated or truncated:
            break
    assert truncated and not terminated and steps == 250
    assert abs(info["force"] - 50.0) < 0.01
    assert reward > -0.01
