"""The ``ros2 run`` lookup: packages through the ament index, executables in lib/<pkg>."""

from pathlib import Path

import pytest

from surveillance_sim.harness.processes import executable, package_prefix


def fake_prefix(root: Path, package: str, exe: str) -> Path:
    prefix = root / package
    index = prefix / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True)
    (index / package).write_text("")
    (prefix / "lib" / package).mkdir(parents=True)
    script = prefix / "lib" / package / exe
    script.write_text("#!/bin/sh\n")
    script.chmod(0o755)
    return prefix


def test_lookup_takes_the_first_prefix_that_indexes_the_package(tmp_path: Path) -> None:
    a = fake_prefix(tmp_path / "a", "pkg_a", "node_a")
    b = fake_prefix(tmp_path / "b", "pkg_b", "node_b")
    env = {"AMENT_PREFIX_PATH": f"{a}:{b}"}
    assert package_prefix("pkg_b", env) == b
    assert executable("pkg_a", "node_a", env) == a / "lib" / "pkg_a" / "node_a"


def test_lookup_names_what_is_missing(tmp_path: Path) -> None:
    a = fake_prefix(tmp_path / "a", "pkg_a", "node_a")
    env = {"AMENT_PREFIX_PATH": str(a)}
    with pytest.raises(LookupError, match="pkg_b"):
        package_prefix("pkg_b", env)
    with pytest.raises(LookupError, match="no executable 'other'"):
        executable("pkg_a", "other", env)
