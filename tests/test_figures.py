"""Tests of usvctl.offline.figures: the four PNGs are written, decode to the figure's size and are not blank, each
figure plots the run's data (paths, outputs and desired values, F and T, heading differences) with axes that
show all of it, and importing the module is cheap."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from usvctl.config import scenario_from_dict
from usvctl.offline.figures import DPI, write_figures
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


@pytest.fixture
def figures(monkeypatch):
    """The matplotlib Figure behind each PNG, captured as it is saved (its artists outlive plt.close)."""
    from matplotlib.figure import Figure

    saved = {}
    real = Figure.savefig

    def savefig(self, fname, *args, **kwargs):
        saved[Path(fname).name] = self
        return real(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    return saved


def check_pngs(paths, out: Path, figs: dict) -> None:
    """Each PNG decodes to the size of its figure at DPI, and is not blank: a fair share of non-white pixels,
    and the colour of every Axes' first data line is somewhere in the picture."""
    from matplotlib.colors import to_rgb
    from matplotlib.image import imread

    assert sorted(p.name for p in paths) == sorted(NAMES)
    for p in paths:
        assert p.parent == out and p.is_file()
        assert p.read_bytes()[:8] == PNG_MAGIC, p.name
        img = imread(p)[:, :, :3]
        w, h = figs[p.name].get_size_inches() * DPI
        assert img.shape[:2] == (round(h), round(w)), (p.name, img.shape)
        assert (img < 0.9).any(axis=2).mean() > 0.01, p.name                    # more than a blank canvas
        for ax in figs[p.name].axes:
            line = next((ln for ln in ax.get_lines() if len(ln.get_xdata()) > 1), None)
            assert line is not None, (p.name, "an Axes without data")
            close = (np.abs(img - np.array(to_rgb(line.get_color()))) < 0.04).all(axis=2)
            assert close.sum() > 30, (p.name, line.get_label(), line.get_color())


def line(ax, label: str):
    found = [ln for ln in ax.get_lines() if ln.get_label() == label]
    assert len(found) == 1, (label, [ln.get_label() for ln in ax.get_lines()])
    return found[0]


def assert_same(a, b) -> None:
    np.testing.assert_array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float))


def assert_shows(ax, x, y) -> None:
    """The view limits include every finite data value (a wrong limit or a wrong series hides data)."""
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert x0 <= np.nanmin(x) and np.nanmax(x) <= x1, (ax.get_xlim(), np.nanmin(x), np.nanmax(x))
    assert y0 <= np.nanmin(y) and np.nanmax(y) <= y1, (ax.get_ylim(), np.nanmin(y), np.nanmax(y))


def wrap_deg(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def check_figures(figs: dict, result) -> None:
    """What each figure plots is the run's data, against its own time base (seed Fig. 4-13's quantities)."""
    sc, t, X = result.scenario, result.t, result.states
    followers = [b for b in sc.boats if b.law in ("lpsi", "ll")]
    # paths: every boat's (x, y), all of it in view
    ax, = figs["paths.png"].axes
    for k, b in enumerate(sc.boats):
        ln = next(ln for ln in ax.get_lines() if ln.get_label().startswith(f"boat {b.id} ("))
        assert_same(ln.get_xdata(), X[:, k, 0])
        assert_same(ln.get_ydata(), X[:, k, 1])
    assert_shows(ax, X[:, :, 0], X[:, :, 1])
    # outputs: each follower's two outputs and desired values; l in m, psi in degrees (unwrapped: mod 360)
    axes = np.array(figs["outputs.png"].axes).reshape(len(followers), 2)
    for row, b in zip(axes, followers):
        y = np.array(result.boats[b.id].outputs, dtype=float)
        yd = np.array(result.boats[b.id].desired, dtype=float)
        names = ([f"l{b.neighbours[0]}{b.id}", f"psi{b.neighbours[0]}{b.id}"] if b.law == "lpsi"
                 else [f"l{j}{b.id}" for j in b.neighbours])
        for c, (a, name) in enumerate(zip(row, names)):
            got, want = line(a, name), line(a, f"{name} desired")
            assert_same(got.get_xdata(), t)
            if name.startswith("psi"):
                for ln, ref in ((got, y[:, c]), (want, yd[:, c])):
                    ok = np.isfinite(ref)
                    assert np.isfinite(ln.get_ydata()).tolist() == ok.tolist()
                    assert np.abs(wrap_deg(ln.get_ydata()[ok] - np.degrees(ref[ok]))).max() < 1e-9, name
            else:
                assert_same(got.get_ydata(), y[:, c])
                assert_same(want.get_ydata(), yd[:, c])
            assert_shows(a, t, np.concatenate([got.get_ydata(), want.get_ydata()]))
    # forces: F and T applied by every controlled boat
    a1, a2 = figs["forces.png"].axes
    for k, b in enumerate(sc.boats):
        if b.law != "virtual":
            for a, series in ((a1, result.F), (a2, result.T)):
                ln = line(a, f"boat {b.id}")
                assert_same(ln.get_xdata(), t)
                assert_same(ln.get_ydata(), series[:, k])
                assert_shows(a, t, series[:, k])
    # delta: heading difference to the first neighbour, wrapped to [-180, 180) deg
    ax, = figs["delta.png"].axes
    for b in followers:
        j = b.neighbours[0]
        ln = line(ax, f"delta{j}{b.id} = theta{j} - theta{b.id}")
        d = np.degrees(X[:, result.column(j), 2] - X[:, result.column(b.id), 2])
        assert np.abs(wrap_deg(ln.get_ydata() - d)).max() < 1e-9
        assert ((-180.0 <= ln.get_ydata()) & (ln.get_ydata() < 180.0)).all()
        assert_shows(ax, t, ln.get_ydata())


def test_writes_four_valid_pngs(ll_result, tmp_path, figures):
    out = tmp_path / "figs" / "nested"  # created on demand
    check_pngs(write_figures(ll_result, out), out, figures)
    check_figures(figures, ll_result)


def test_lpsi_and_shape_change(tmp_path, figures):
    """l-psi outputs (psi in degrees) and a shape change, on a cut 4.3a run that includes the change."""
    data = yaml.safe_load((SCENARIOS / "seed-4.3a-rect-to-triangle.yaml").read_text())
    data["duration"] = 12.0
    data["schedule"][1].update({"at": 4.0, "over": 5.0})
    result = simulate(scenario_from_dict(data, "cut-4.3a"))
    check_pngs(write_figures(result, tmp_path), tmp_path, figures)
    check_figures(figures, result)


def test_import_does_not_import_matplotlib():
    code = "import sys, usvctl.offline.figures; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
