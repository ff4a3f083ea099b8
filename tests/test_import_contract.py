"""The package's layers (pyproject.toml, [tool.importlinter]): cli > service > offline | adapters > config >
core, no Zenoh or pymavlink below the adapters, nothing in usvctl imports the simulator, and the simulator
sits on the core. import-linter reads every import statement, function-level ones included; a probe import
of an adapter from usvctl.core.laws breaks three of the four contracts (checked by hand when they were
written)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from waiting import remaining

ROOT = Path(__file__).resolve().parents[1]


def test_import_contracts_are_kept():
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    assert exe, "import-linter is a test dependency (pip install -e '.[test]')"
    r = subprocess.run([exe, "--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=remaining())
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    assert "4 kept, 0 broken" in r.stdout, r.stdout[-2000:]
