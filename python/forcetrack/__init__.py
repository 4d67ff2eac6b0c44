"""forcetrack: force-tracking impedance control with variable target stiffness, in Python.

The simulator is Rust (the ``forcetrack._forcetrack`` extension); this package re-exports it:

- :func:`run` runs a scenario as ``forcetrack run`` does, without writing files: ``run.summary``
  has exactly the keys of ``summary.json``, ``run.data`` one numpy array per CSV column;
- :class:`Sim` steps the closed loop one control period (or physics step) at a time, with the
  built-in controller or with offsets (or a force-axis impedance) set from Python;
- :mod:`forcetrack.gym` wraps :class:`Sim` as a gymnasium environment (``pip install gymnasium``);
- :func:`sweep` runs a parameter sweep as ``forcetrack sweep`` does, on local threads or as one
  Ray task per point (``executor="ray"``), and :func:`sweep_table` prints its result.

Every error forcetrack reports (a scenario that does not load, gains the stability check
rejects, a step after the end) raises :class:`ForceTrackError` with the message the CLI prints
after ``error:``; wrong argument types raise ``TypeError``. The GIL is released while Rust runs.

"""

from ._forcetrack import ForceTrackError, Run, Sim, __version__, run
from ._sweep import sweep
from ._sweep import table as sweep_table

__all__ = ["ForceTrackError", "Run", "Sim", "run", "sweep", "sweep_table", "__version__"]
