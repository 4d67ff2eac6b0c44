"""The Python examples run and say what they promise."""

import subprocess
import sys


def test_own_controller(root):
    out = subprocess.run(
        [sys.executable, str(root / "examples/python/own_controller.py"), "--duration", "2"],
        cwd=root,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "built-in" in out and "PI (Python)" in out
