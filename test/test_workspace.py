"""The workspace after ``make build``: ament index, executables, environment."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ros_harness import WORKSPACE, executable, installed_executables

PACKAGES = ("surveillance_msgs_py", "surveillance_sim", "surveillance_synth")


@pytest.mark.parametrize("package", PACKAGES)
def test_package_is_found_through_the_ament_index(package: str) -> None:
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    prefix = Path(get_package_prefix(package))
    assert prefix == WORKSPACE / "install" / package
    share = Path(get_package_share_directory(package))
    assert (share / "package.xml").is_file()
    assert f"<name>{package}</name>" in (share / "package.xml").read_text()


def test_every_node_package_installs_its_executables_to_lib() -> None:
    assert "sim_node" in installed_executables("surveillance_sim")
    assert {"executor_node", "surveillance-synth"} <= set(
        installed_executables("surveillance_synth")
    )


def test_python_m_surveillance_synth_help_works_from_the_venv() -> None:
    venv_python = WORKSPACE / ".venv" / "bin" / "python"
    out = subprocess.run(
        [str(venv_python), "-m", "surveillance_synth", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("usage: surveillance_synth")


def test_console_script_is_installed_in_the_package_and_the_venv() -> None:
    for script in (
        executable("surveillance_synth", "surveillance-synth"),
        WORKSPACE / ".venv" / "bin" / "surveillance-synth",
    ):
        out = subprocess.run(
            [str(script), "--version"], capture_output=True, text=True, timeout=60, check=False
        )
        assert out.returncode == 0, out.stderr
        assert out.stdout.startswith("surveillance_synth ")


def test_environment_script_keeps_dds_on_loopback_with_own_domain_and_logs() -> None:
    script = WORKSPACE / "scripts" / "with_ros_env"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("ROS_", "SURVEILLANCE_"))}
    env["ROS_DOMAIN_ID"] = "0"
    code = (
        "import os, json; print(json.dumps({k: os.environ.get(k) for k in "
        "('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID', 'ROS_LOG_DIR', "
        "'SURVEILLANCE_RUN_DIR', 'AMENT_PREFIX_PATH')}))"
    )
    out = subprocess.run(
        [str(script), sys.executable, "-c", code],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    import json

    seen = json.loads(out.stdout)
    assert seen["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert 1 <= int(seen["ROS_DOMAIN_ID"]) <= 101
    assert Path(seen["ROS_LOG_DIR"]).parent == Path(seen["SURVEILLANCE_RUN_DIR"])
    prefixes = seen["AMENT_PREFIX_PATH"].split(os.pathsep)
    assert str(WORKSPACE / "install" / "surveillance_synth") in prefixes
    assert str(WORKSPACE / ".venv") in prefixes


def test_two_concurrent_runs_get_different_domains() -> None:
    script = WORKSPACE / "scripts" / "with_ros_env"
    show = [sys.executable, "-c", "import os; print(os.environ['ROS_DOMAIN_ID'], flush=True)"]
    hold = [
        *show[:2],
        "import os, sys; print(os.environ['ROS_DOMAIN_ID'], flush=True); sys.stdin.readline()",
    ]
    holder = subprocess.Popen(
        [str(script), *hold], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout is not None
        first = holder.stdout.readline().strip()
        others = {
            subprocess.run(
                [str(script), *show], capture_output=True, text=True, timeout=60, check=True
            ).stdout.strip()
            for _ in range(5)
        }
        assert first.isdigit()
        assert first not in others
    finally:
        assert holder.stdin is not None
        holder.stdin.close()
        holder.wait(timeout=30)
