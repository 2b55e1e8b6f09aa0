"""A program from Python: the phase each tick, the transitions, a request."""

import csv
import subprocess

import numpy as np
import pytest

import qpstack
from conftest import SPECS


def test_the_pick_and_place_runs_its_phases_as_the_rust_run_does(cli, tmp_path):
    """The phases a Python loop sees, tick by tick, are the `phase` column of
    `qpstack run` (an index into summary.json's program.phases)."""
    out = tmp_path / "run"
    subprocess.run(
        [cli, "run", str(SPECS / "ur5e_pick_place.ron"), "--set", "scenario.duration=4",
         "--out", str(out), "--no-replay"],
        capture_output=True,
    )
    with open(out / "timeseries.csv") as f:
        recorded = [int(float(r["phase"])) for r in csv.DictReader(f)]
    c = qpstack.Controller.from_spec(SPECS / "ur5e_pick_place.ron")
    phases = c.phases
    assert phases[0] == "approach" and phases[-1] == "retreat" and len(phases) == 8
    assert c.phase == "approach"
    dt = 1.0 / 500.0
    q = c.initial_positions()
    seen = []
    for k in range(len(recorded)):
        tick = c.step(q, k * dt)
        seen.append(phases.index(tick["phase"]))
        q = q + tick["joint_velocities"] * dt
    assert seen == recorded
    t = c.transitions
    assert [(x["from"], x["to"]) for x in t[:2]] == [("approach", "descend"), ("descend", "hold")]
    assert all("converged" in x["why"] for x in t) and t[0]["time"] > 1.0


def test_a_requested_transition_is_taken_at_the_next_tick():
    c = qpstack.Controller.from_spec(SPECS / "ur5e_pick_place.ron")
    q = c.initial_positions()
    assert c.step(q, 0.0)["phase"] == "approach"
    c.request_transition("carry")
    assert c.step(q, 0.002)["phase"] == "carry" and c.phase == "carry"
    assert c.transitions == [{"time": 0.002, "from": "approach", "to": "carry", "why": "requested"}]
    with pytest.raises(qpstack.ControllerError, match="no phase `cary`"):
        c.request_transition("cary")


def test_without_a_program_there_is_no_phase():
    c = qpstack.Controller.from_spec(SPECS / "ur5e_circle.ron")
    assert c.phase is None and c.phases == [] and c.transitions == []
    assert c.step(c.initial_positions(), 0.0)["phase"] is None
    with pytest.raises(qpstack.ControllerError, match="runs no program"):
        c.request_transition("carry")


def test_run_reports_the_program_it_ran():
    s = qpstack.run(SPECS / "ur5e_pick_place.ron", overrides={"scenario.duration": 4})
    p = s["program"]
    assert p["phases"][0] == "approach" and p["transitions"][0]["to"] == "descend"
    # Stopped at 4 s, mid-program: not finished, and no failure.
    assert p["finished"] is False and "failure" not in p
    plain = qpstack.run(SPECS / "ur5e_circle.ron", overrides={"scenario.duration": 0.1})
    assert "program" not in plain
