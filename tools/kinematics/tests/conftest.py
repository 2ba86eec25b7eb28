import os
import pathlib
import subprocess

import pytest

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parents[2]


@pytest.fixture(scope="session")
def dump():
    """The kernel's `kinematics_dump` example (built by `cargo xtask test-kinematics`;
    TANDEM_KINEMATICS_DUMP overrides; built here with cargo when missing)."""
    env = os.environ.get("TANDEM_KINEMATICS_DUMP")
    b = pathlib.Path(env) if env else ROOT / "target" / "debug" / "examples" / "kinematics_dump"
    if not env:
        subprocess.run(
            ["cargo", "build", "-q", "-p", "tandem-kernel", "--example", "kinematics_dump"], cwd=ROOT, check=True
        )
    assert b.exists(), f"{b} missing"
    return b
