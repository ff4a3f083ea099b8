"""Replay of a recorded run (`usvctl sim` of seed-4.3a into a run folder, then `usvctl view --run`): the slider at t
shows every boat at the trace's position at t, in the page's state and where it is drawn; play moves on, pause
stops; the page is read-only and asks nothing of any other host."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from usvctl.offline.trace import read_trace

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "config" / "scenarios" / "seed-4.3a-rect-to-triangle.yaml"
TOLERANCE_M = 0.5


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run")
    subprocess.run([sys.executable, "-m", "usvctl", "sim", str(SCENARIO), "--out", str(out), "--no-figures",
                    "--quiet"], check=True)
    return out


def _slide(page, t: float) -> None:
    page.evaluate("""(t) => { const s = document.getElementById('slider'); s.value = t;
                             s.dispatchEvent(new Event('input')); }""", t)


def test_the_slider_at_t_shows_the_boats_at_the_traces_positions(run_dir, view_process, open_page, tmp_path):
    header, table = read_trace(run_dir / "trace.csv")
    col = {n: i for i, n in enumerate(header)}
    ids = sorted({int(n.split("_")[1]) for n in header[1:]})
    view = view_process("--run", str(run_dir))
    p = open_page(view.url)
    page = p.page
    page.wait_for_function("() => window.usvView && window.usvView.mode === 'replay' && window.usvView.frames > 0")
    assert page.evaluate("() => window.usvView.may_command") is False
    assert page.is_hidden("#controls")
    for t in (0.0, 17.35, 42.0, 61.5, float(table[-1, 0])):
        _slide(page, t)
        page.wait_for_function("(t) => Math.abs(window.usvView.t - t) < 0.051 && "
                               "Object.values(window.usvView.boats).every(b => b.drawnStamp === window.usvView.t)", arg=t)
        state = page.evaluate("""() => { const V = window.usvView; return {t: V.t, view: Object.assign({}, V.view),
            boats: Object.values(V.boats).map(b => ({id: b.id, x: b.x, y: b.y, sx: b.sx, sy: b.sy}))}; }""")
        k = int(np.flatnonzero(table[:, 0] <= state["t"] + 1e-9)[-1])       # the trace's row at the page's t
        assert abs(table[k, 0] - t) <= 0.05 + 1e-9, (table[k, 0], t)       # the trace's step (20 Hz)
        v = state["view"]
        assert sorted(b["id"] for b in state["boats"]) == ids
        for b in state["boats"]:
            want = (table[k, col[f"x_{b['id']}"]], table[k, col[f"y_{b['id']}"]])
            assert abs(b["x"] - want[0]) < 1e-3 and abs(b["y"] - want[1]) < 1e-3, (t, b, want)
            drawn = (v["ox"] + (b["sx"] - v["cx"]) / v["scale"], v["oy"] - (b["sy"] - v["cy"]) / v["scale"])
            assert np.hypot(drawn[0] - want[0], drawn[1] - want[1]) <= TOLERANCE_M, (t, b, drawn, want)
    page.screenshot(path=str(tmp_path / "replay.png"))

    _slide(page, 10.0)
    page.click("#play")
    page.wait_for_function("() => window.usvView.t > 12.0")
    page.click("#play")                 # pause
    paused = page.evaluate("() => window.usvView.t")
    frames = page.evaluate("() => window.usvView.frames")
    page.wait_for_function("(n) => window.usvView.frames >= n", arg=frames)
    page.wait_for_timeout(300)          # not an assertion on time: a pause must hold over any interval
    assert page.evaluate("() => window.usvView.t") == paused
    assert page.inner_text("#play") == "Play"
    assert not p.foreign_requests(view.url), p.foreign_requests(view.url)
    assert not p.errors, p.errors
