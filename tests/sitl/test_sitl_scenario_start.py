"""The simulator starts a usvctl scenario's boats exactly where `usvctl sim` does (same resolution)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from sitl.fleet_file import FleetError, fleet_from_dict
from usvctl.config import load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "config" / "scenarios"


def test_slot_offsets_defaults_and_virtual_leaders_resolve_like_the_core():
    for name in ("seed-4.3a-rect-to-triangle", "seed-4.2-ll-line"):
        path = SCENARIOS / f"{name}.yaml"
        sc = load_scenario(path)
        fleet = fleet_from_dict(yaml.safe_load(path.read_text()), str(path))
        real = [b for b in sc.boats if b.law != "virtual"]
        assert [b.id for b in fleet.boats] == [b.id for b in real]
        for spec, b in zip(fleet.boats, real):
            assert spec.initial == tuple(b.initial)
            assert spec.vessel == b.vessel
        assert [b.sysid for b in fleet.boats] == list(range(1, len(real) + 1))


def test_scenario_errors_name_file_and_field(tmp_path):
    data = yaml.safe_load((SCENARIOS / "seed-4.2-ll-line.yaml").read_text())
    data["boats"][2]["neighbours"] = [1, 9]
    with pytest.raises(FleetError, match=r"bad\.yaml: boats\[2\]\.neighbours: unknown neighbour 9"):
        fleet_from_dict(data, "bad.yaml")
