"""For the whole suite.

MAVLINK20 is set before any test module is imported: pymavlink picks its MAVLink version once, at the first
import of pymavlink.mavutil, so a module that set it at its own import came too late whenever an earlier module
(in any order pytest collects) had imported pymavlink first.

Every test's uuv-gcs session files are in a folder of its own: a session the developer runs is never used.
"""

import os

import pytest

os.environ["MAVLINK20"] = "1"


@pytest.fixture(autouse=True)
def _private_gcs_session_dir(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("UUV_GCS_SESSION_DIR", str(tmp_path_factory.mktemp("gcs-session")))
