"""Tests of usvctl.offline.figures: the four PNGs are written and valid, and importing the module is cheap."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from usvctl.config import scenario_from_dict
from usvctl.offline.figures import write_figures
from usvctl.offline.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
NAMES = ["paths.png", "outputs.png", "forces.png", "delta.png"]


def short_result(name: str, duration: float):
    data = yaml.safe_load((SCENARIOS / name).read_text())
    data["duration"] = duration
    return simulate(scenario_from_dict(data, name))


@pytest.fixture(scope="module")
def ll_result():
    return short_result("seed-4.2-ll-line.yaml", 10.0)


def check_pngs(paths, out: Path) -> None:
    assert sorted(p.name for p in paths) == sorted(NAMES)
    for p in paths:
        assert p.parent == out and p.is_file()
        data = p.read_bytes()
        assert data[:8] == PNG_MAGIC, p.name
        assert 10_000 < len(data) < 2_000_000, (p.name, len(data))


def test_writes_four_valid_pngs(ll_result, tmp_path):
    out = tmp_path / "figs" / "nested"  # created on demand
    check_pngs(write_figures(ll_result, out), out)


def test_lpsi_and_shape_change(tmp_path):
    """l-psi outputs (psi in degrees) and a shape change, on a cut 4.3a run that includes the change."""
    data = yaml.safe_load((SCENARIOS / "seed-4.3a-rect-to-triangle.yaml").read_text())
    data["duration"] = 12.0
    data["schedule"][1].update({"at": 4.0, "over": 5.0})
    check_pngs(write_figures(simulate(scenario_from_dict(data, "cut-4.3a")), tmp_path), tmp_path)


def test_import_does_not_import_matplotlib():
    code = "import sys, usvctl.offline.figures; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
