"""Shared paths: the repository root, the bundled scenarios, the CLI binary."""

import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "assets" / "scenarios"


@pytest.fixture
def root() -> pathlib.Path:
    return ROOT


@pytest.fixture
def forcetrack_bin() -> pathlib.Path:
    """The CLI: $FORCETRACK_BIN, else the workspace's release build ($CARGO_TARGET_DIR or
    target/). CI builds it before the Python tests; elsewhere a missing one skips."""
    env = os.environ.get("FORCETRACK_BIN")
    if env:
        path = pathlib.Path(env)
    else:
        target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
        path = target / "release" / "forcetrack"
    if not path.exists():
        if os.environ.get("CI"):
            pytest.fail(f"the forcetrack binary {path} is missing (set FORCETRACK_BIN)")
        pytest.skip(f"no forcetrack binary at {path}: cargo build --release, or set FORCETRACK_BIN")
    return path
