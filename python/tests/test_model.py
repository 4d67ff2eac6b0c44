"""forcetrack.Model / Sim / VecSim: the model reused, the CSV's names, step(n), exact save
points, VecSim against independent Sims."""

import numpy as np
import pytest

import forcetrack
from forcetrack import _forcetrack

FIG06 = "assets/scenarios/fig06.toml"
NOISY = {"sensor.noise_std": [0.5, 0.01]}


@pytest.fixture(autouse=True)
def _cwd(root, monkeypatch):
    monkeypatch.chdir(root)


@pytest.fixture(scope="module")
def model():
    from conftest import ROOT

    return forcetrack.Model.from_file(ROOT / FIG06, NOISY, duration=0.5)


def bits(a):
    """The rows' bits (NaN compares equal to the same NaN)."""
    return np.ascontiguousarray(a).view(np.uint64)


def rows(sim, periods, **step):
    out = []
    for _ in range(periods):
        sim.step(**step)
        out.append(sim.row.copy())
    return np.array(out)


def test_names_are_the_runs_columns(model):
    run = forcetrack.run(FIG06, NOISY, duration=0.01)
    assert model.columns == run.columns == list(run.data.keys())
    sim = forcetrack.Sim(model)
    assert list(sim.data.keys()) == model.columns
    assert sim.row.shape == (len(model.columns),) and sim.row.dtype == np.float64


def test_a_sim_steps_as_the_run(model):
    sim = forcetrack.Sim(model)
    sim.reset()
    assert sim.step(250) is None
    run = forcetrack.run(FIG06, NOISY, duration=0.5)
    # The last row of period 250 is the run's row 499, every column to the bit.
    last = np.array([run.data[c][499] for c in model.columns])
    assert np.array_equal(bits(sim.row), bits(last))
    assert float(sim.data["t_s"]) == run.data["t_s"][499]


def test_observations_are_updated_in_place_and_read_only(model):
    sim = forcetrack.Sim(model)
    row, f = sim.row, sim.data["f_n"]
    assert f.shape == () and np.shares_memory(f, row)
    sim.step(100)
    assert row is sim.row and float(f) == sim.row[model.columns.index("f_n")] != 0.0
    with pytest.raises(ValueError):
        row[0] = 1.0


def test_two_sims_of_one_model_agree_and_reset_loads_nothing(model):
    loads = _forcetrack._counters()
    a, b = forcetrack.Sim(model), forcetrack.Sim(model)
    a.reset(seed=3)
    b.reset(seed=3)
    ra, rb = rows(a, 60), rows(b, 60)
    assert np.array_equal(bits(ra), bits(rb))
    for seed in range(20):
        a.reset(seed=seed)
    # No scenario parsed, no loop built from scratch: the model's loop is cloned.
    assert _forcetrack._counters() == loads
    a.reset(seed=3)
    assert np.array_equal(bits(rows(a, 60)), bits(ra))
    b.reset(seed=4)
    assert not np.array_equal(bits(rows(b, 60)), bits(ra))


def test_step_n_is_n_steps(model):
    a, b = forcetrack.Sim(model), forcetrack.Sim(model)
    a.reset(seed=5)
    b.reset(seed=5)
    for _ in range(37):
        a.step()
    b.step(37)
    assert np.array_equal(bits(a.row), bits(b.row)) and a.time == b.time
    a.step(5, offset=[0.015, 0.0, 0.0])
    for _ in range(5):
        b.step(offset=[0.015, 0.0, 0.0])
    assert np.array_equal(bits(a.row), bits(b.row))


def test_step_n_stops_at_the_end(model):
    sim = forcetrack.Sim(model)
    sim.step(10_000)
    assert sim.done and sim.complete and sim.time == pytest.approx(0.5)
    with pytest.raises(forcetrack.ForceTrackError, match="complete"):
        sim.step()


def test_state_continues_bit_for_bit(model):
    sim = forcetrack.Sim(model)
    sim.reset(seed=11)
    sim.step(40)
    saved = sim.state()
    assert saved.time == sim.time
    a = rows(sim, 60)
    sim.step(20)
    sim.set_state(saved)
    assert sim.time == saved.time
    b = rows(sim, 60)
    assert np.array_equal(bits(a), bits(b))
    # Into another Sim of the model too; not into one of another model.
    other = forcetrack.Sim(model)
    other.set_state(saved)
    assert np.array_equal(bits(rows(other, 60)), bits(a))
    stranger = forcetrack.Sim(forcetrack.Model.from_file(FIG06, duration=0.1))
    with pytest.raises(forcetrack.ForceTrackError, match="another model"):
        stranger.set_state(saved)


def test_deprecated_constructor_keeps_the_old_returns():
    with pytest.warns(DeprecationWarning):
        sim = forcetrack.Sim(FIG06, duration=0.1)
    obs = sim.step()
    assert set(obs) >= {"time", "force", "k", "force_error"}
    assert obs["force"][0] == float(sim.data["f_n"])
    with pytest.raises(TypeError):
        forcetrack.Sim(forcetrack.Model.from_file(FIG06), duration=1.0)


def test_bad_input_is_a_forcetrack_error(tmp_path):
    with pytest.raises(forcetrack.ForceTrackError):
        forcetrack.Model.from_string("name = 'x'\nduration = -1.0\n")
    with pytest.raises(forcetrack.ForceTrackError):
        forcetrack.Model.from_file(tmp_path / "missing.toml")


@pytest.mark.parametrize("threads", [1, 2])
def test_vecsim_equals_independent_sims(model, threads):
    n = 3
    vs = forcetrack.VecSim(model, n, threads)
    assert vs.rows.shape == (n, len(model.columns)) and vs.threads == threads
    vs.reset(seeds=[1, 2, 3])
    offsets = np.zeros((n, 3))
    offsets[:, 0] = [0.014, 0.015, 0.016]
    vs.step(20)
    vs.step(10, offsets=offsets)
    impedance = np.array([[2000.0, 100.0], [1000.0, 50.0], [500.0, 200.0]])
    vs.step(5, impedance=impedance)
    for i in range(n):
        sim = forcetrack.Sim(model)
        sim.reset(seed=i + 1)
        sim.step(20)
        sim.step(10, offset=list(offsets[i]))
        sim.set_force_impedance(*impedance[i])
        sim.step(5)
        assert np.array_equal(bits(vs.rows[i]), bits(sim.row)), i
    assert np.array_equal(vs.data["f_n"], vs.rows[:, model.columns.index("f_n")])
    assert not vs.done.any()


def test_vecsim_mask_end_and_autoreset(model):
    vs = forcetrack.VecSim(model, 2, 2, autoreset=True)
    vs.step(10, mask=np.array([True, False]))
    assert vs.times[0] > 0.0 and vs.times[1] == 0.0
    vs.step(10_000)
    assert vs.done.all() and vs.complete.all()
    # The next step resets the ended runs instead of stepping them (next-step auto-reset).
    vs.step()
    assert not vs.done.any() and (vs.times == 0.0).all()
    assert all(s is not None for s in vs.seeds)
    with pytest.raises(ValueError):
        vs.step(offsets=np.zeros((3, 3)))
