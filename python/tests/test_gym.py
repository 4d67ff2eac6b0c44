"""forcetrack.gym: the registered environment and the vector env pass gymnasium's checks and
behave; the vector env equals gymnasium's SyncVectorEnv of the single env."""

import filecmp

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import forcetrack  # noqa: E402,F401  (registers the ids)
from forcetrack.gym import DEFAULT_SCENARIO, ForceTrackingEnv, ForceTrackingVectorEnv  # noqa: E402

ENV_ID = "forcetrack/ForceTracking-v0"


@pytest.fixture(autouse=True)
def _cwd(root, monkeypatch):
    monkeypatch.chdir(root)


@pytest.mark.parametrize("action", ["stiffness", "offset"])
def test_check_env(action):
    env = ForceTrackingEnv("assets/scenarios/fig06.toml", action=action, duration=0.2)
    check_env(env, skip_render_check=True)


def test_registered_make_passes_check_env():
    env = gym.make(ENV_ID, duration=0.2)
    assert isinstance(env.unwrapped, ForceTrackingEnv)
    check_env(env.unwrapped, skip_render_check=True)
    env.reset(seed=0)
    env.step(env.action_space.sample())


def test_the_bundled_scenario_is_fig06(root):
    text = DEFAULT_SCENARIO.read_text().replace('file = "walls/flat.toml"', 'file = "../walls/flat.toml"')
    assert text == (root / "assets/scenarios/fig06.toml").read_text()
    assert filecmp.cmp(DEFAULT_SCENARIO.parent / "walls/flat.toml", root / "assets/walls/flat.toml", shallow=False)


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


@pytest.mark.parametrize("action", ["stiffness", "offset"])
def test_vector_env_equals_sync_vector_env(action):
    """What gymnasium 1.4 offers for vector envs (no checker): the spaces, the dtypes, seeded
    determinism, fresh arrays per step, next-step auto-reset, all against SyncVectorEnv."""
    kwargs = {"scenario": "assets/scenarios/fig06.toml", "action": action, "duration": 0.03}
    n = 3
    ours = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    assert isinstance(ours, ForceTrackingVectorEnv)
    assert ours.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    sync = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync", **kwargs)
    assert ours.single_observation_space == sync.single_observation_space
    assert ours.single_action_space == sync.single_action_space
    o1, _ = ours.reset(seed=7)
    o2, _ = sync.reset(seed=7)
    assert o1.dtype == np.float32 and ours.observation_space.contains(o1)
    assert np.array_equal(o1, o2)
    rng = np.random.default_rng(0)
    previous, resets = o1, 0
    for _ in range(40):  # 15 periods an episode: two auto-resets
        a = rng.uniform(-1, 1, size=ours.action_space.shape).astype(np.float32)
        r1 = ours.step(a)
        r2 = sync.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            assert np.array_equal(x, y)
        assert r1[2].dtype == bool and r1[3].dtype == bool
        assert ours.observation_space.contains(r1[0])
        assert not np.shares_memory(r1[0], previous)
        previous = r1[0]
        resets += int(r1[3].any())
    assert resets >= 2
    ours.close()
    sync.close()


def test_vector_env_default_scenario():
    env = gym.make_vec(ENV_ID, num_envs=2, duration=0.01, threads=2)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2, 5)
    env.step(np.zeros((2, 2), dtype=np.float32))
