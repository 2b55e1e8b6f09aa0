"""run, kinematics, solve_qp give what the `qpstack` program gives."""

import json
import subprocess
import threading
import time

import numpy as np
import pytest

import qpstack
from conftest import SPECS


def test_solve_qp_matches_cli(cli, tmp_path):
    P = np.array([[4.0, 1.0], [1.0, 2.0]])
    q = np.array([1.0, 1.0])
    A = np.array([[1.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
    l = np.array([1.0, 0.0, 0.0])
    u = np.array([1.0, 0.7, 0.7])
    problem = tmp_path / "p.json"
    problem.write_text(json.dumps({"P": P.tolist(), "q": q.tolist(), "A": A.tolist(), "l": l.tolist(), "u": u.tolist()}))
    for solver in qpstack.backends():
        got = qpstack.solve_qp(P, q, A, l, u, solver=solver)
        want = json.loads(subprocess.run([cli, "solve-qp", str(problem), "--solver", solver],
                                         check=True, capture_output=True, text=True).stdout)
        assert got["status"] == want["status"]
        assert got["iterations"] == want["iterations"]
        assert got["x"].tolist() == want["x"]
        assert got["objective"] == want["objective"]


def test_kinematics_matches_cli(cli, tmp_path):
    config = {"shoulder_lift_joint": -1.2, "elbow_joint": 0.9}
    path = tmp_path / "config.json"
    path.write_text(json.dumps(config))
    want = json.loads(subprocess.run(
        [cli, "kinematics", "--robot", "ur5e", "--config", str(path), "--frames", "tool0"],
        check=True, capture_output=True, text=True).stdout)
    assert qpstack.kinematics(robot="ur5e", config=config, frames=["tool0"]) == want
    with pytest.raises(ValueError):
        qpstack.kinematics(robot="ur5e", frames=["nope"])


def test_kinematics_refuses_what_the_cli_refuses(cli):
    """Conflicting arguments were silently ignored here, refused there."""
    urdf = SPECS.parent / "robots" / "ur5e" / "ur5e.urdf"
    for args, cli_args, message in [
        (dict(robot="ur5e", urdf=urdf), ["--robot", "ur5e", "--urdf", str(urdf)], "not both"),
        (dict(robot="ur5e", mobile_base=True), ["--robot", "ur5e", "--mobile-base"], "mobile_base"),
    ]:
        with pytest.raises(ValueError, match=message):
            qpstack.kinematics(**args)
        assert subprocess.run([cli, "kinematics", *cli_args], capture_output=True).returncode == 2


def test_run_summary_matches_cli(cli, tmp_path):
    out = tmp_path / "run"
    subprocess.run([cli, "run", str(SPECS / "ur5e_circle.ron"), "--set", "scenario.duration=1",
                    "--out", str(out), "--no-replay"], check=True, capture_output=True)
    want = json.loads((out / "summary.json").read_text())
    got = qpstack.run(SPECS / "ur5e_circle.ron", overrides={"scenario.duration": 1})
    for s in (want, got):
        s.pop("tick_time_us")
    assert got == want
    # out= writes the folder too.
    got = qpstack.run(SPECS / "ur5e_circle.ron", out=tmp_path / "py", overrides=["scenario.duration=0.1"])
    assert json.loads((tmp_path / "py" / "summary.json").read_text())["ticks"] == got["ticks"] == 50


def test_run_releases_the_gil():
    """A Python thread keeps counting while `run` runs in another."""
    counts = []
    done = threading.Event()

    def runner():
        qpstack.run(SPECS / "pr2_vkc.ron", overrides={"scenario.duration": 2.0})
        done.set()

    t = threading.Thread(target=runner)
    n = 0
    t.start()
    time.sleep(0.01)
    while not done.is_set():
        n += 1
        if n % 1000 == 0:
            counts.append(time.perf_counter())
    t.join()
    # Held GIL: the counter would stall for the whole run (seconds). Released:
    # it counts throughout, with no gap near the run's length.
    assert n > 10000, n
    gaps = np.diff(counts)
    assert gaps.max() < 0.5, gaps.max()
