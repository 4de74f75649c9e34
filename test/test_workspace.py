"""The workspace after ``make build``: ament index, executables, environment."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ros_harness import WORKSPACE, executable

PACKAGES = ("surveillance_msgs_py", "surveillance_sim", "surveillance_synth")


@pytest.mark.parametrize("package", PACKAGES)
def test_package_is_found_through_the_ament_index(package: str) -> None:
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    prefix = Path(get_package_prefix(package))
    assert prefix == WORKSPACE / "install" / package
    share = Path(get_package_share_directory(package))
    assert (share / "package.xml").is_file()
    assert f"<name>{package}</name>" in (share / "package.xml").read_text()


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


#: The rosdep key of every third-party module the packages import (rosdistro's
#: rosdep/python.yaml; ROS packages are their own keys). mcap has no key of its own:
#: mcap-ros2-support (pip) requires it.
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "yaml": "python3-yaml",
    "PIL": "python3-pil",
    "matplotlib": "python3-matplotlib",
    "tqdm": "python3-tqdm",
    "numba": "python3-numba",
    "rosbags": "python3-rosbags-pip",
    "pymetis": "python3-pymetis-pip",
    "dask": "python3-dask-pip",
    "distributed": "python3-distributed-pip",
    "pymavlink": "python3-pymavlink-pip",
    "mcap": "mcap-ros2-support",
    "mcap_ros2": "mcap-ros2-support",
    "foxglove": "python3-foxglove-sdk-pip",
    "pytest": "python3-pytest",
    "hypothesis": "python3-hypothesis",
}
ROS_PACKAGES = {
    "rclpy",
    "ament_index_python",
    "builtin_interfaces",
    "diagnostic_msgs",
    "geometry_msgs",
    "nav_msgs",
    "rcl_interfaces",
    "rosgraph_msgs",
    "std_msgs",
    "std_srvs",
    "visualization_msgs",
}


def _imports(folder: Path) -> set[str]:
    import ast

    found: set[str] = set()
    for path in folder.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return found


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml_lists_every_dependency_the_code_imports_by_its_rosdep_key(
    package: str,
) -> None:
    """So ``rosdep install --from-paths src`` installs what a full ROS 2 install lacks."""
    import xml.etree.ElementTree as ET

    source = WORKSPACE / "src" / package
    manifest = ET.parse(source / "package.xml").getroot()
    run = {e.text for e in manifest if e.tag in ("exec_depend", "depend")}
    test = run | {e.text for e in manifest if e.tag == "test_depend"}
    ours = {*PACKAGES, "test", "synth_testlib", "dask_testlib", "report_testlib"}
    ours.add("test_occupancy_map")  # test_map_starts draws its maps with its helpers
    for folder, listed in ((source / package, run), (source / "test", test)):
        for module in sorted(_imports(folder) - set(sys.stdlib_module_names) - {"__future__"}):
            if module in ours:
                if module in PACKAGES and module != package:
                    assert module in listed, f"{package}: {module} is not in package.xml"
                continue
            key = module if module in ROS_PACKAGES else ROSDEP_KEYS.get(module)
            assert key is not None, f"{package} imports {module}: no rosdep key known here"
            assert key in listed, (
                f"{package}: {folder.name} imports {module}, package.xml lacks {key}"
            )
