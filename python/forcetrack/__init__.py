"""forcetrack: force-tracking impedance control with variable target stiffness, in Python.

The simulator is Rust (the ``forcetrack._forcetrack`` extension); this package re-exports it:

- :func:`run` runs a scenario as ``forcetrack run`` does, without writing files: ``run.summary``
  has exactly the keys of ``summary.json``, ``run.data`` one numpy array per CSV column;
- :class:`Model` and :class:`Sim`, shaped like MuJoCo's ``MjModel``/``MjData``: a Model is a
  scenario loaded once (parsed, the start pose solved, the stability check passed, the loop
  built); ``Sim(model)`` is one run over it: ``reset(seed)`` (no parse, no IK),
  ``step(n=1, offset=None)`` (n control periods, the GIL released), the observation in
  preallocated arrays updated in place, named as the CSV's columns (``sim.row``,
  ``sim.data["f_n"]``; the names are ``Model.columns``), and exact save points
  (``sim.state()`` / ``sim.set_state(s)``, a bit-identical continuation);
- :class:`VecSim` steps N runs of a model together on Rust threads, ``(N, …)`` arrays;
- :mod:`forcetrack.gym`: gymnasium environments, registered as
  ``"forcetrack/ForceTracking-v0"`` on import when gymnasium is installed
  (``gymnasium.make`` and ``gymnasium.make_vec``, the latter over :class:`VecSim`);
- :func:`sweep` runs a parameter sweep as ``forcetrack sweep`` does, on local threads or as one
  Ray task per point (``executor="ray"``), and :func:`sweep_table` prints its result.

Every error forcetrack reports (a scenario that does not load, gains the stability check
rejects, a step after the end) raises :class:`ForceTrackError` with the message the CLI prints
after ``error:``; wrong argument types raise ``TypeError``. The GIL is released while Rust runs.
See ``docs/python.md``.
"""

from ._forcetrack import ForceTrackError, Model, Run, Sim, SimState, VecSim, __version__, run
from ._sweep import sweep
from ._sweep import table as sweep_table

__all__ = [
    "ForceTrackError",
    "Model",
    "Run",
    "Sim",
    "SimState",
    "VecSim",
    "run",
    "sweep",
    "sweep_table",
    "__version__",
]


def _register() -> None:
    """Registers the gymnasium ids (gymnasium ≥ 1.0 has no plugin entry points: on import)."""
    try:
        import gymnasium
    except ImportError:
        return
    if "forcetrack/ForceTracking-v0" not in gymnasium.registry:
        gymnasium.register(
            id="forcetrack/ForceTracking-v0",
            entry_point="forcetrack.gym:ForceTrackingEnv",
            vector_entry_point="forcetrack.gym:ForceTrackingVectorEnv",
        )


_register()
