"""Shared paths: the repository's specs, the Rust `qpstack` program and the
Rust custom-task example."""

import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SPECS = ROOT / "specs"
EXAMPLES = ROOT / "examples"


def built(env, name):
    """`env`'s path, else a built target/{release,debug}/`name`."""
    if os.environ.get(env):
        return os.environ[env]
    targets = [os.environ.get("CARGO_TARGET_DIR"), str(ROOT / "target")]
    for t in filter(None, targets):
        for profile in ("release", "debug"):
            p = Path(t) / profile / name
            if p.exists():
                return str(p)
    return None


def qpstack_binary():
    """QPSTACK_BIN, else a built target/{release,debug}/qpstack, else the one on PATH."""
    return built("QPSTACK_BIN", "qpstack") or shutil.which("qpstack")


@pytest.fixture(scope="session")
def cli():
    """The Rust program; scripts/python-test builds it and sets QPSTACK_BIN."""
    b = qpstack_binary()
    if b is None:
        if os.environ.get("QPSTACK_REQUIRE_CLI"):
            pytest.fail("no qpstack binary: build it with cargo build -p qpstack-specs --bin qpstack")
        pytest.skip("no qpstack binary (set QPSTACK_BIN)")
    return b


@pytest.fixture(scope="session")
def custom_task_example():
    """The Rust `examples/custom_task.rs` program; scripts/python-test builds
    it and sets QPSTACK_CUSTOM_TASK_BIN."""
    b = built("QPSTACK_CUSTOM_TASK_BIN", "examples/custom_task")
    if b is None:
        if os.environ.get("QPSTACK_REQUIRE_CLI"):
            pytest.fail("no custom_task example: cargo build -p qpstack-specs --example custom_task")
        pytest.skip("no custom_task example (set QPSTACK_CUSTOM_TASK_BIN)")
    return b
