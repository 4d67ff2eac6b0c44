"""forcetrack.Sim in its deprecated form, ``Sim(scenario, ...)`` returning the old ``obs``
dicts: stepping, the offset override, reset determinism, the end of a run (kept working)."""

import math

import numpy as np
import pytest

import forcetrack

FIG06 = "assets/scenarios/fig06.toml"

pytestmark = pytest.mark.filterwarnings("ignore:Sim\\(scenario:DeprecationWarning")


@pytest.fixture(autouse=True)
def _cwd(root, monkeypatch):
    monkeypatch.chdir(root)


def test_500_periods_match_the_run():
    sim = forcetrack.Sim(FIG06)
    obs = sim.reset()
    assert obs["time"] == 0.0 and obs["force_error"] == sim.desired_force
    for _ in range(500):
        obs = sim.step()
    assert sim.time == pytest.approx(1.0) and not sim.done
    # The last row of period 500 is the run's row 999, to the bit.
    run = forcetrack.run(FIG06, duration=1.0)
    assert obs["time"] == run.data["t_s"][999]
    assert obs["force"][0] == run.data["f_n"][999]
    assert obs["x_dc"][0] == run.data["x_dc_m"][999]
    assert obs["k"] == run.data["k_n_per_m"][999]
    assert obs["force"].shape == (3,) and obs["q"].shape == (len(sim.joint_names),)
    # Settled on f_d within the predicted steady error.
    assert abs(obs["force_error"]) < 1e-3


def test_offset_override_drives_the_force():
    sim = forcetrack.Sim(FIG06, duration=1.0)
    sim.reset()
    # x_dc = 0.015 m: X_c 5 mm into the 1e4 N/m wall, about 50 N.
    for _ in range(400):
        obs = sim.step(offset=[0.015, 0.0, 0.0])
    assert obs["x_dc"][0] == 0.015 and obs["x_dc"][1] == 0.0
    assert math.isnan(obs["k"])
    assert 40.0 < obs["force"][0] < 60.0
    # Pull back: contact is lost.
    for _ in range(100):
        obs = sim.step(offset=[0.03, 0.0, 0.0])
    assert obs["force"][0] == 0.0
    with pytest.raises(TypeError):
        sim.step(offset=[0.0, 0.0])


def test_the_watchdog_applies_to_an_override():
    sim = forcetrack.Sim(FIG06, duration=1.0)
    sim.reset()
    obs = sim.step(offset=[-0.5, 0.0, 0.0])
    assert sim.done and not sim.complete
    assert "watchdog.max_offset" in sim.stop_reason
    with pytest.raises(forcetrack.ForceTrackError, match="the run has stopped"):
        sim.step()
    assert obs["x_dc"][0] == -0.5


def test_reset_is_deterministic_and_the_seed_drives_the_noise():
    noisy = {"sensor.noise_std": [0.5, 0.01]}
    sim = forcetrack.Sim(FIG06, noisy, duration=0.2)

    def trajectory(seed):
        sim.reset(seed=seed)
        return np.array([sim.step()["force"][0] for _ in range(50)])

    a, b, c = trajectory(7), trajectory(7), trajectory(8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_a_run_ends_complete():
    sim = forcetrack.Sim(FIG06, duration=0.01)
    sim.reset()
    while not sim.done:
        sim.step()
    assert sim.complete and sim.stop_reason is None and sim.time == pytest.approx(0.01)
    with pytest.raises(forcetrack.ForceTrackError, match="complete"):
        sim.step_physics()


def test_force_impedance_schedule():
    sim = forcetrack.Sim(FIG06, duration=1.0)
    sim.reset()
    mass, damping, stiffness = sim.force_impedance
    sim.set_force_impedance(2 * stiffness, damping)
    assert sim.force_impedance == (mass, damping, 2 * stiffness)
    for _ in range(400):
        obs = sim.step()
    # The steady error of the new k0: f_d/(1 + 2·k0·k_f).
    assert obs["force_error"] == pytest.approx(50.0 / (1 + 2e6), abs=2e-4)
    with pytest.raises(forcetrack.ForceTrackError):
        sim.set_force_impedance(-1.0, damping)
