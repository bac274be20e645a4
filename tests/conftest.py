"""Every test's uuv-gcs session files in a folder of its own: a session the developer runs is never used."""

import pytest


@pytest.fixture(autouse=True)
def _private_gcs_session_dir(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("UUV_GCS_SESSION_DIR", str(tmp_path_factory.mktemp("gcs-session")))
