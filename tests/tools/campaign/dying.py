"""Pool tasks whose worker process dies (SIGKILL), for the engine tests; importable by a spawned worker.

UUV_TEST_DYING_DIR names a folder shared with the test: ``once`` dies the
first time it is given run 1 (a marker file remembers), ``always`` dies
whenever it is given run 2; every other run is flown by run_one.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

from tools.campaign.runs import run_one


def _die() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def once(spec, index):
    marker = Path(os.environ["UUV_TEST_DYING_DIR"]) / f"died-{index}"
    if index == 1 and not marker.exists():
        marker.write_text("")
        _die()
    return run_one(spec, index)


def always(spec, index):
    if index == 2:
        (Path(os.environ["UUV_TEST_DYING_DIR"]) / f"died-{index}-{os.getpid()}").write_text("")
        _die()
    return run_one(spec, index)
