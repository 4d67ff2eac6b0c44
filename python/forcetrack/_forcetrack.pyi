"""Type stubs of the Rust extension ``forcetrack._forcetrack``."""

import os
from typing import Any, Mapping, Sequence

import numpy as np
import numpy.typing as npt

__version__: str

class ForceTrackError(Exception):
    """An error forcetrack reports (load, validation, stability refusal, a failed run, a step
    after the end); the message is the one the CLI prints after ``error:``."""

class Run:
    """A finished (or stopped) run."""

    @property
    def summary(self) -> dict[str, Any]:
        """``summary.json`` as a dict, exactly its keys."""
    @property
    def data(self) -> dict[str, npt.NDArray[np.float64]]:
        """One float64 array per CSV column (``t_s``, ``f_n``, ``k_n_per_m`` NaN where undefined, …,
        the surface columns ``f_normal_n``, ``f_tangential_n``, ``normal_error_deg``, ``tilt_deg``,
        ``path_deviation_m``, ``in_contact`` 1.0/0.0)."""
    @property
    def surface(self) -> dict[str, Any]:
        """The summary's surface metrics, ``summary["surface"]``: ``frame`` and the motion's
        normal force error, friction, normal angle error, tilt and path deviation (``None``
        where undefined)."""
    @property
    def complete(self) -> bool:
        """Whether the run reached its duration."""
    @property
    def stop_reason(self) -> str | None:
        """Why it stopped early, or ``None``."""
    @property
    def columns(self) -> list[str]:
        """The column names, in the CSV's order."""

def run(
    scenario: str | os.PathLike[str],
    overrides: dict[str, Any] | None = None,
    *,
    duration: float | None = None,
    mcap: str | os.PathLike[str] | None = None,
) -> Run:
    """Run a scenario (a path, or TOML text) as ``forcetrack run`` does, without files.

    ``overrides`` maps dotted keys of the scenario file to values (``{"controller.kf": 500.0}``);
    ``duration`` simulates only the first seconds; ``mcap`` also writes the run as an MCAP
    file of ROS 2 messages, as ``forcetrack run --mcap`` does. Raises :class:`ForceTrackError` on gains the
    stability check rejects, with the CLI's message."""

class Model:
    """A scenario loaded once (parsed, the start pose solved, checked, its loop built):
    immutable, shared by every :class:`Sim` and :class:`VecSim` made from it."""

    @staticmethod
    def from_file(
        path: str | os.PathLike[str],
        overrides: dict[str, Any] | None = None,
        *,
        duration: float | None = None,
    ) -> Model: ...
    @staticmethod
    def from_string(
        text: str, overrides: dict[str, Any] | None = None, *, duration: float | None = None
    ) -> Model: ...
    @property
    def columns(self) -> list[str]:
        """The observation's names in order: the CSV's columns (``Run.data``'s keys)."""
    @property
    def name(self) -> str: ...
    @property
    def physics_dt(self) -> float: ...
    @property
    def control_period(self) -> float: ...
    @property
    def duration(self) -> float: ...
    @property
    def desired_force(self) -> float: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def periods(self) -> int:
        """Control periods in the duration."""
    @property
    def force_impedance(self) -> tuple[float, float, float]:
        """The force axis's nominal ``(mass, damping, stiffness)``."""

class SimState:
    """An exact save point of a :class:`Sim` (opaque)."""

    @property
    def time(self) -> float: ...

class Sim:
    """One run of a :class:`Model`; the observation in preallocated arrays updated in place.

    ``Sim(scenario, overrides, duration=...)`` (a path or TOML text) is deprecated: it loads a
    model itself and its ``reset``/``step``/``step_physics`` return the old ``obs`` dict."""

    def __init__(
        self,
        model: Model | str | os.PathLike[str],
        overrides: dict[str, Any] | None = None,
        *,
        duration: float | None = None,
    ) -> None: ...
    def reset(self, seed: int | None = None) -> None:
        """Back to ``t = 0`` (no parse, no IK); ``seed`` seeds the sensor noise."""
    def step(self, n: int = 1, offset: Sequence[float] | None = None) -> None:
        """``n`` control periods (the GIL released); ``offset`` (3 floats, m) replaces ``x_dc``."""
    def step_physics(self, offset: Sequence[float] | None = None) -> None:
        """One physics step; ``offset`` as in :meth:`step`."""
    def state(self) -> SimState:
        """An exact save point."""
    def set_state(self, state: SimState) -> None:
        """Continue from a save point (of the same model), bit for bit."""
    @property
    def model(self) -> Model: ...
    @property
    def row(self) -> npt.NDArray[np.float64]:
        """The last row, ``Model.columns`` in order; updated in place, read-only."""
    @property
    def data(self) -> Mapping[str, npt.NDArray[np.float64]]:
        """Column name → 0-d view into :attr:`row`."""
    @property
    def columns(self) -> list[str]: ...
    def set_force_impedance(self, stiffness: float, damping: float) -> None:
        """The force axis's target stiffness ``k0`` (N/m) and damping ``b`` (N·s/m) from the next tick on."""
    @property
    def force_impedance(self) -> tuple[float, float, float]:
        """``(mass, damping, stiffness)`` of the force axis in force."""
    @property
    def obs(self) -> dict[str, Any]:
        """Deprecated (use :attr:`data`): fresh arrays with the old names ``time``, ``force``
        (3), ``tool_position``, ``desired_position``, ``compliant_position``, ``q``, ``x_dc``,
        ``k``, ``force_error``, ``desired_force``, ``depth``, ``wall_stiffness``."""
    @property
    def done(self) -> bool: ...
    @property
    def complete(self) -> bool: ...
    @property
    def time(self) -> float: ...
    @property
    def stop_reason(self) -> str | None: ...
    @property
    def physics_dt(self) -> float: ...
    @property
    def control_period(self) -> float: ...
    @property
    def duration(self) -> float: ...
    @property
    def desired_force(self) -> float: ...
    @property
    def name(self) -> str: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def seed(self) -> int | None: ...

class VecSim:
    """``num_envs`` runs of a model stepped together on ``threads`` Rust threads per call."""

    def __init__(self, model: Model, num_envs: int, threads: int = 0, *, autoreset: bool = False) -> None: ...
    def reset(
        self, seeds: Sequence[int | None] | None = None, mask: npt.NDArray[np.bool_] | None = None
    ) -> None: ...
    def step(
        self,
        n: int = 1,
        offsets: npt.NDArray[np.float64] | None = None,
        impedance: npt.NDArray[np.float64] | None = None,
        mask: npt.NDArray[np.bool_] | None = None,
    ) -> None: ...
    @property
    def rows(self) -> npt.NDArray[np.float64]:
        """``(num_envs, columns)``, updated in place, read-only."""
    @property
    def data(self) -> Mapping[str, npt.NDArray[np.float64]]: ...
    @property
    def done(self) -> npt.NDArray[np.bool_]: ...
    @property
    def complete(self) -> npt.NDArray[np.bool_]: ...
    @property
    def stop_reasons(self) -> list[str | None]: ...
    @property
    def times(self) -> npt.NDArray[np.float64]: ...
    @property
    def seeds(self) -> list[int | None]: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def threads(self) -> int: ...
    @property
    def model(self) -> Model: ...
    def __len__(self) -> int: ...

def _counters() -> tuple[int, int]:
    """(models loaded, loops built from scratch) by the Model/Sim/VecSim API in this process."""

# Sweep primitives (use forcetrack.sweep): JSON texts in and out.
def _sweep_run(
    path: str,
    grid: dict[str, list[Any]] | None = None,
    *,
    metric: str | None = None,
    duration: float | None = None,
    jobs: int = 0,
    out: str | None = None,
    resume: bool = False,
    overwrite: bool = False,
    point_timeout: float | None = None,
) -> str:
    """A whole sweep on local threads: the text of its ``sweep.json`` (with ``out``, its
    rows logged durably there and ``sweep.json``/``sweep.csv`` written)."""
def _sweep_plan(
    path: str,
    grid: dict[str, list[Any]] | None = None,
    *,
    metric: str | None = None,
    duration: float | None = None,
) -> tuple[list[tuple[str, str]], str]:
    """Each point's pending row (JSON) and scenario TOML text, and the base scenario's path."""
def _sweep_point(pending: str, text: str, scenario_path: str) -> str:
    """One planned point run from its text: its row's JSON."""
def _sweep_assemble(
    path: str,
    rows: list[str],
    grid: dict[str, list[Any]] | None = None,
    *,
    metric: str | None = None,
    duration: float | None = None,
    out: str | None = None,
) -> str:
    """The ``sweep.json`` text of rows run elsewhere (with ``out``, also written there)."""

class SweepLog:
    """An open ``rows.jsonl`` of a sweep driven from Python."""
    def push(self, row: str, wall_s: float) -> None:
        """Appends a finished point's row (JSON), fsynced before returning."""

def _sweep_open(
    path: str,
    out: str,
    grid: dict[str, list[Any]] | None = None,
    *,
    metric: str | None = None,
    duration: float | None = None,
    jobs: int = 1,
    resume: bool = False,
    overwrite: bool = False,
) -> tuple[SweepLog, list[str]]:
    """Opens ``out`` as ``forcetrack sweep --out`` does: the log and the rows already there."""
