"""The synthesis core imports with rclpy made unimportable (only the nodes need it)."""

import subprocess
import sys
import textwrap

BLOCK_AND_IMPORT = textwrap.dedent(
    """
    import importlib, importlib.abc, pkgutil, sys

    class NoRos(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in {"rclpy", "rcl_interfaces", "ament_index_python"}:
                raise ImportError(f"{name} is blocked for this test")
            return None

    sys.meta_path.insert(0, NoRos())
    try:
        import rclpy  # noqa: F401
    except ImportError:
        pass
    else:
        raise SystemExit("the blocker let rclpy through")

    import surveillance_synth
    imported = []
    for info in pkgutil.walk_packages(surveillance_synth.__path__, "surveillance_synth."):
        if info.name.startswith("surveillance_synth.nodes") or info.name.endswith("__main__"):
            continue
        importlib.import_module(info.name)
        imported.append(info.name)
    assert "surveillance_synth.cli" in imported, imported
    leaked = sorted(m for m in sys.modules if m.split(".")[0] == "rclpy")
    assert not leaked, leaked
    print(len(imported))
    """
)


def run_python(code: str) -> subprocess.CompletedProcess[str]:
    """``code`` in a fresh interpreter (nothing imported yet); it must exit 0."""
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode == 0, out.stdout + out.stderr
    return out


def test_core_imports_without_rclpy() -> None:
    out = run_python(BLOCK_AND_IMPORT)
    assert int(out.stdout.strip()) >= 1


def test_the_nodes_do_need_rclpy() -> None:
    """The blocker is real: importing a node module under it fails."""
    code = BLOCK_AND_IMPORT.split("import surveillance_synth")[0] + (
        "\nimport surveillance_synth.nodes.executor_node\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode != 0
    assert "blocked for this test" in out.stderr


CHECKERS_WITHOUT_SOLVER = textwrap.dedent(
    """
    import sys
    import surveillance_synth.refinement.concrete_counterexample
    import surveillance_synth.runtime.execution
    import surveillance_synth.solve.strategy
    import surveillance_synth.check.verify
    engines = {
        "surveillance_synth.abstraction.abstract_game", "surveillance_synth.abstraction.explore",
        "surveillance_synth.abstraction.compiled_explorer",
        "surveillance_synth.abstraction.reference", "surveillance_synth.kernels",
        "surveillance_synth.kernels.constants", "surveillance_synth.kernels.attractor",
        "surveillance_synth.kernels.explorer",
        "surveillance_synth.refinement.counterexample_analysis",
        "surveillance_synth.refinement.exact_race", "surveillance_synth.refinement.liveness",
        "surveillance_synth.refinement.loop", "surveillance_synth.refinement.propagation",
        "surveillance_synth.refinement.safety", "surveillance_synth.solve.solved_game",
        "surveillance_synth.solve.gr1",
    }
    loaded = sorted(m for m in sys.modules if m.split(".")[0] == "numba" or m in engines)
    print(",".join(loaded))
    """
)


def test_strategies_counterexamples_and_their_checks_load_without_the_solver() -> None:
    """The executor and ``verify`` read and check answers with code independent of the engines."""
    out = run_python(CHECKERS_WITHOUT_SOLVER)
    assert out.stdout.strip() == "", out.stdout
