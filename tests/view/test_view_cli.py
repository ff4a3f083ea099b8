"""`usvctl view`'s command line: clear refusals of bad flags and files (exit status 2), --help."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

FLEET = Path(__file__).resolve().parent / "fleet-3.yaml"


def _view(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usvctl", "view", *args], capture_output=True, text=True, timeout=60)


def test_help_explains_the_view_and_its_security():
    r = _view("--help")
    assert r.returncode == 0
    for words in ("--fleet", "--run", "--token-file", "127.0.0.1", "read-only", "HOLD ALL", "logged"):
        assert words in r.stdout, words


def test_beyond_loopback_without_a_token_file_is_refused():
    r = _view("--fleet", str(FLEET), "--listen", "0.0.0.0:8080")
    assert r.returncode == 2 and "needs --token-file" in r.stderr, r.stderr


def test_bad_listen_and_token_files_are_named(tmp_path):
    r = _view("--fleet", str(FLEET), "--listen", "8080")
    assert r.returncode == 2 and "expected HOST:PORT" in r.stderr, r.stderr
    loose = tmp_path / "loose.token"
    loose.write_text("a-long-enough-token-for-the-view\n")
    os.chmod(loose, 0o644)
    r = _view("--fleet", str(FLEET), "--listen", "0.0.0.0:0", "--token-file", str(loose))
    assert r.returncode == 2 and "loose.token" in r.stderr and "a-long-enough" not in r.stderr, r.stderr
    short = tmp_path / "short.token"
    short.write_text("abc\n")
    os.chmod(short, 0o600)
    r = _view("--fleet", str(FLEET), "--token-file", str(short))
    assert r.returncode == 2 and "at least 16 characters" in r.stderr, r.stderr
    r = _view("--fleet", str(FLEET), "--token-file", str(tmp_path / "none.token"))
    assert r.returncode == 2 and "none.token" in r.stderr, r.stderr


def test_a_folder_that_is_no_run_is_named(tmp_path):
    (tmp_path / "trace.csv").write_text("t\n")
    r = _view("--run", str(tmp_path), "--listen", "127.0.0.1:0")
    assert r.returncode == 2 and "missing metrics.json, scenario.resolved.yaml" in r.stderr, r.stderr
    r = _view("--run", str(tmp_path / "nowhere"), "--listen", "127.0.0.1:0")
    assert r.returncode == 2 and "not a folder" in r.stderr, r.stderr
    r = _view("--fleet", str(FLEET), "--run", str(tmp_path))
    assert r.returncode == 2 and "not allowed with" in r.stderr, r.stderr
