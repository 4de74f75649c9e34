"""The package's public API: every name in ``__all__`` resolves, and its example runs."""

import ast
import doctest
import subprocess
import sys
from pathlib import Path

import surveillance_synth


def test_the_docstring_example_runs() -> None:
    failed, attempted = doctest.testmod(surveillance_synth, raise_on_error=False)
    assert attempted >= 8
    assert failed == 0


def test_every_public_name_resolves_to_its_module() -> None:
    for name in surveillance_synth.__all__:
        value = getattr(surveillance_synth, name)
        if name != "__version__":
            assert value.__module__ == surveillance_synth._EXPORTS[name], name
    assert set(surveillance_synth.__all__) <= set(dir(surveillance_synth))


def test_an_unknown_name_is_an_attribute_error() -> None:
    try:
        surveillance_synth.no_such_name  # noqa: B018
    except AttributeError as exc:
        assert "no_such_name" in str(exc)
    else:
        raise AssertionError("an unknown name resolved")


def test_importing_the_package_imports_nothing_heavy() -> None:
    code = (
        "import sys, surveillance_synth; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in "
        "{'numpy', 'yaml', 'PIL', 'surveillance_synth'}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "['surveillance_synth']"


def _seen_by_type_checkers() -> dict[str, str]:
    """The names ``if TYPE_CHECKING:`` imports in the package's source, and their modules."""
    tree = ast.parse(Path(surveillance_synth.__file__).read_text())
    guarded = [
        n for n in tree.body if isinstance(n, ast.If) and ast.unparse(n.test) == "TYPE_CHECKING"
    ]
    assert len(guarded) == 1
    seen: dict[str, str] = {}
    for node in guarded[0].body:
        assert isinstance(node, ast.ImportFrom) and node.module is not None
        for alias in node.names:
            assert alias.asname == alias.name, alias.name  # an explicit re-export
            seen[alias.name] = node.module
    return seen


def test_type_checkers_see_exactly_the_names_imported_at_run_time() -> None:
    # three readers, three declarations: _EXPORTS is what __getattr__ imports at run time,
    # the TYPE_CHECKING block what mypy and an editor see, the literal __all__ what ruff
    # and ``import *`` read; a name added to one but not the others fails here
    assert _seen_by_type_checkers() == surveillance_synth._EXPORTS
    assert sorted(surveillance_synth.__all__) == sorted(["__version__", *_seen_by_type_checkers()])
