"""Type stubs of the Rust extension ``forcetrack._forcetrack``."""

import os
from typing import Any, Sequence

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
) -> Run:
    """Run a scenario (a path, or TOML text) as ``forcetrack run`` does, without files.

    ``overrides`` maps dotted keys of the scenario file to values (``{"controller.kf": 500.0}``);
    ``duration`` simulates only the first seconds. Raises :class:`ForceTrackError` on gains the
    stability check rejects, with the CLI's message."""

class Sim:
    """The closed loop of a scenario, stepped from Python."""

    def __init__(
        self,
        scenario: str | os.PathLike[str],
        overrides: dict[str, Any] | None = None,
        *,
        duration: float | None = None,
    ) -> None: ...
    def reset(self, seed: int | None = None) -> dict[str, Any]:
        """Back to ``t = 0``; ``seed`` seeds the sensor noise. Returns the observation."""
    def step(self, offset: Sequence[float] | None = None) -> dict[str, Any]:
        """One control period; ``offset`` (3 floats, m) replaces the built-in offsets ``x_dc``."""
    def step_physics(self, offset: Sequence[float] | None = None) -> dict[str, Any]:
        """One physics step; ``offset`` as in :meth:`step`."""
    def set_force_impedance(self, stiffness: float, damping: float) -> None:
        """The force axis's target stiffness ``k0`` (N/m) and damping ``b`` (N·s/m) from the next tick on."""
    @property
    def force_impedance(self) -> tuple[float, float, float]:
        """``(mass, damping, stiffness)`` of the force axis in force."""
    @property
    def obs(self) -> dict[str, Any]:
        """The observation after the last step (fresh arrays): ``time``, ``force`` (3),
        ``tool_position`` (3), ``desired_position`` (3), ``compliant_position`` (3), ``q``,
        ``x_dc`` (3), ``k`` (NaN where undefined), ``force_error``, ``desired_force``,
        ``depth``, ``wall_stiffness``."""
    @property
    def done(self) -> bool:
        """Whether the run has ended (complete or stopped)."""
    @property
    def complete(self) -> bool:
        """Whether the run reached its duration without a stop."""
    @property
    def time(self) -> float:
        """The simulated time reached (s)."""
    @property
    def stop_reason(self) -> str | None:
        """Why the run stopped, or ``None``."""
    @property
    def physics_dt(self) -> float:
        """The physics step (s)."""
    @property
    def control_period(self) -> float:
        """The control period (s)."""
    @property
    def duration(self) -> float:
        """The scenario's duration (s)."""
    @property
    def desired_force(self) -> float:
        """The desired force ``f_d`` (N)."""
    @property
    def name(self) -> str:
        """The scenario's name."""
    @property
    def joint_names(self) -> list[str]:
        """Joint names, in the order of ``obs["q"]``."""
    @property
    def seed(self) -> int | None:
        """The sensor-noise seed of the last ``reset(seed=...)``, or ``None``."""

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
