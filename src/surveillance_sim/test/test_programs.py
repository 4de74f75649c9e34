"""Every program of the suite answers a bad argument the same way: one line, exit 2."""

import pytest

from synth_testlib import run_module

PROGRAMS = {
    "surveillance_synth": "surveillance_synth",
    "report": "surveillance_sim.report.cli",
    "recover_bag": "surveillance_sim.recording.recovery",
    "simulate": "surveillance_sim.simulator.campaign",
}


@pytest.mark.parametrize("prog", sorted(PROGRAMS))
@pytest.mark.parametrize("args", [("--no-such-option\x1b[2J",), ()])
def test_a_bad_or_missing_argument_is_one_line_and_exit_2(prog: str, args: tuple[str, ...]) -> None:
    out = run_module(PROGRAMS[prog], *args)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith(f"{prog}: error: "), lines[0]
    assert "\x1b" not in out.stderr
    assert out.stdout == ""


@pytest.mark.parametrize("prog", sorted(PROGRAMS))
def test_help_names_the_program_and_exits_0(prog: str) -> None:
    out = run_module(PROGRAMS[prog], "--help")
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(f"usage: {prog} ")
