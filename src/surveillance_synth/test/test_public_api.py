"""The package's public API: every name in ``__all__`` resolves, and its example runs."""

import doctest
import subprocess
import sys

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


def test_all_lists_exactly_the_exports() -> None:
    assert sorted(surveillance_synth.__all__) == sorted(
        ["__version__", *surveillance_synth._EXPORTS]
    )
