"""Fixtures of the view's tests: a headless Chromium (Debian's /usr/bin/chromium driven by Playwright), the
e2e harness on the path, and a ``usvctl view`` process.

Without /usr/bin/chromium the browser tests skip, naming why, unless USVCTL_REQUIRE_BROWSER=1 (CI sets it in
.ci/run): then they fail, so that CI never skips them silently.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "e2e"))       # fleet_harness

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run", "--disable-quic"]


def _need_browser() -> None:
    why = None
    if not CHROMIUM.exists():
        why = f"{CHROMIUM} is missing (apt-get install chromium chromium-driver fonts-dejavu-core)"
    else:
        try:
            import playwright.sync_api  # noqa: F401
        except ImportError:
            why = "the playwright package is missing (pip install -e '.[test]')"
    if why is None:
        return
    if os.environ.get("USVCTL_REQUIRE_BROWSER") == "1":
        pytest.fail(f"USVCTL_REQUIRE_BROWSER=1 but {why}")
    pytest.skip(f"browser test skipped: {why}")


@pytest.fixture(scope="module")
def browser():
    _need_browser()
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


class Page:
    """A page of the view with every request it made (to check that none leaves the server) and its errors.
    ``bypass_csp``: Playwright's waits evaluate strings, which the page's own CSP (no eval) forbids."""

    def __init__(self, browser, url: str):
        self.url = url
        self.context = browser.new_context(viewport={"width": 1400, "height": 850}, bypass_csp=True)
        self.page = self.context.new_page()
        self.requests: list[str] = []
        self.errors: list[str] = []
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)

    def foreign_requests(self, base: str) -> list[str]:
        origin = re.match(r"(https?://[^/]+)", base).group(1)
        ws_origin = origin.replace("http", "ws", 1)
        return [u for u in self.requests if not (u.startswith(origin + "/") or u.startswith(ws_origin + "/"))]

    def close(self) -> None:
        self.context.close()


@pytest.fixture
def open_page(browser):
    pages = []

    def make(url: str) -> Page:
        p = Page(browser, url)
        pages.append(p)
        p.page.goto(url)
        return p

    yield make
    for p in pages:
        p.close()


class ViewProcess:
    """``usvctl view ARGS --listen 127.0.0.1:0`` as a process; ``url`` from its readiness line."""

    def __init__(self, args: list[str], log: Path):
        from waiting import wait_for
        self.log = log
        self.fh = open(log, "w")
        self.proc = subprocess.Popen([sys.executable, "-m", "usvctl", "view", *args, "--listen", "127.0.0.1:0"],
                                     stdout=self.fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True)

        def ready():
            if self.proc.poll() is not None:
                raise AssertionError(f"usvctl view exited {self.proc.returncode}:\n{log.read_text()}")
            m = re.search(r" at (http://\S+/)", log.read_text())
            return m and m.group(1)
        self.url = wait_for(ready, "usvctl view's readiness line", 0.05)

    def text(self) -> str:
        return self.log.read_text()

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self.fh.close()


@pytest.fixture
def view_process(tmp_path):
    made = []

    def make(*args: str) -> ViewProcess:
        v = ViewProcess(list(args), tmp_path / f"view{len(made)}.log")
        made.append(v)
        return v

    yield make
    for v in made:
        v.stop()
