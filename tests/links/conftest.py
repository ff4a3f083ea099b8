"""Fixtures for the Zenoh bus tests (helpers in bus_helpers.py)."""

from __future__ import annotations

import shutil

import pytest

from bus_helpers import make_pki


@pytest.fixture(scope="session")
def pki(tmp_path_factory):
    """Certificates and the user/password dictionary, made on the fly (see bus_helpers.make_pki)."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl CLI not available to make test certificates")
    return make_pki(tmp_path_factory.mktemp("pki"))
