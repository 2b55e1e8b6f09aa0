"""Ctrl-C during `qpstack.run`: the run stops at the end of a tick, writes
what ran with "complete": false, and raises KeyboardInterrupt."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from conftest import EXAMPLES

CHILD = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, {tests!r})
    import qpstack
    from pytasks import FrameDistance
    print("ready", flush=True)
    try:
        qpstack.run({spec!r}, out={out!r}, overrides={{"scenario.duration": 3600}},
                    tasks={{"frame_distance": FrameDistance}})
    except KeyboardInterrupt as e:
        print(json.dumps(e.summary), flush=True)
        raise
""")


def test_sigint_stops_run(tmp_path):
    """A one-hour run (720 000 ticks, a Python task in the loop) gets SIGINT
    after a second: the process ends with KeyboardInterrupt within seconds."""
    out = tmp_path / "run"
    script = CHILD.format(tests=str(Path(__file__).parent), spec=str(EXAMPLES / "custom_task.ron"), out=str(out))
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "ready"
        time.sleep(1.0)
        sent = time.monotonic()
        child.send_signal(signal.SIGINT)
        stdout, stderr = child.communicate(timeout=60)
        stopped = time.monotonic() - sent
    finally:
        child.kill()
    # An uncaught KeyboardInterrupt ends Python by SIGINT.
    assert child.returncode == -signal.SIGINT, (child.returncode, stderr)
    assert "KeyboardInterrupt" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False
    assert 0 < summary["ticks"] < 720000
    assert json.loads(stdout) == summary  # the exception's `summary` attribute
    rows = (out / "timeseries.csv").read_text().splitlines()
    assert len(rows) == summary["ticks"] + 1  # every tick that ran, and the header
    assert stopped < 30, stopped
