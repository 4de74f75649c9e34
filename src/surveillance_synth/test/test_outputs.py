"""No output lands on another (issue 28, item 8): the red team's cases, each one line, exit 2.

Every verb's files are declared (:mod:`surveillance_synth.cli.files`) and checked before
any work: an output that is an input or another output, a file under a name the proof
folder writes, and a file in the proof folder that the verb did not write are refused,
and what was there is kept byte for byte.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from surveillance_synth.cli.files import RECORD, Files, Kind, Read, Written, check_files
from surveillance_synth.formats.errors import InputError
from synth_testlib import one_line_refusal, run_cli

SYNTH = "surveillance_synth"
WORLD = Path(__file__).resolve().parents[1] / "surveillance_synth" / "worlds" / "paper5x5.yaml"


def test_kstar_refuses_the_strategy_and_the_counterexample_in_one_file(tmp_path: Path) -> None:
    """Red team: exit 0, X held the counterexample and the JSON said it was the strategy."""
    x = tmp_path / "x.json"
    proc = run_cli("kstar", WORLD, "--strategy-out", x, "--counterexample-out", x, "--json")
    one_line_refusal(proc, SYNTH, "--counterexample-out", str(x), "--strategy-out")
    assert proc.stdout == "" and not x.exists()


def test_kstar_refuses_an_output_that_is_a_link_to_the_other(tmp_path: Path) -> None:
    x = tmp_path / "x.json"
    x.write_text("kept\n")
    link = tmp_path / "link.json"
    link.symlink_to(x)
    proc = run_cli("kstar", WORLD, "--strategy-out", x, "--counterexample-out", link)
    one_line_refusal(proc, SYNTH, "--counterexample-out", str(link), "is also --strategy-out")
    assert x.read_text() == "kept\n"


def test_regions_refuses_a_world_output_under_a_name_the_proof_folder_writes(
    tmp_path: Path,
) -> None:
    """Red team: the world asked for with -o was overwritten by region a's strategy."""
    proofs = tmp_path / "P"
    proofs.mkdir()
    out = proofs / "region-a.strategy.json"
    proc = run_cli("regions", WORLD, "--count", "2", "--kstar", "-o", out, "--proof-dir", proofs)
    one_line_refusal(proc, SYNTH, "--output", str(out), "--proof-dir", "region-*.strategy.json")
    assert list(proofs.iterdir()) == []
    beside = proofs / "world.yaml"  # another name in the proof folder is the user's choice
    proc = run_cli("regions", WORLD, "--count", "2", "--kstar", "-o", beside, "--proof-dir", proofs)
    assert proc.returncode == 0, proc.stderr
    assert beside.is_file() and (proofs / "region-a.game.json").is_file()


def test_regions_keeps_a_users_file_in_the_proof_folder_and_replaces_its_own(
    tmp_path: Path,
) -> None:
    """Red team: a user's own region-a.game.json in the proof folder was silently replaced."""
    proofs = tmp_path / "P"
    proofs.mkdir()
    mine = proofs / "region-a.game.json"
    mine.write_text("my own game\n")
    args = ("regions", WORLD, "--count", "2", "--kstar", "--proof-dir", proofs, "--json")
    one_line_refusal(run_cli(*args), SYNTH, "--proof-dir", str(mine), "did not write it")
    assert mine.read_text() == "my own game\n"
    assert sorted(p.name for p in proofs.iterdir()) == ["region-a.game.json"]
    mine.unlink()
    first = run_cli(*args)
    assert first.returncode == 0, first.stderr
    record = json.loads((proofs / RECORD).read_text())["files"]
    written = sorted(p.name for p in proofs.iterdir() if p.name != RECORD)
    assert sorted(record) == written and "region-a.game.json" in written
    again = run_cli(*args)  # its own proofs, unchanged since: replaced without a word
    assert again.returncode == 0, again.stderr
    answers = [json.loads(p.stdout)["regions"] for p in (first, again)]
    # the search's chosen cut (its proofs published from staging) both times, the same
    ks = [[r["k_star"] for r in a] for a in answers]
    assert ks[0] == ks[1] and len(ks[0]) == 2 and all(k is not None for k in ks[0])
    strategy = proofs / "region-b.strategy.json"
    strategy.write_text(strategy.read_text() + " ")  # edited by hand since: the user's now
    one_line_refusal(run_cli(*args), SYNTH, str(strategy), "did not write it")
    assert strategy.read_text().endswith(" ")


def declared(**given: str | None) -> argparse.Namespace:
    """Parsed arguments of a program of :data:`FILES`."""
    return argparse.Namespace(**{"game": None, "out": None, "folder": None, "new": None, **given})


FILES = Files(
    reads=(Read("game", "GAME"), Read("folder", "FOLDER", folder=True)),
    writes=(
        Written("out", "--out"),
        Written("new", "NEW", Kind.NEW_FOLDER, beside="folder", suffix="-new"),
    ),
)


def test_links_are_followed_to_the_input_they_name(tmp_path: Path) -> None:
    """A link output onto an input file, and a link output folder into an input folder."""
    game = tmp_path / "game.json"
    game.write_text("{}")
    link = tmp_path / "link.json"
    link.symlink_to(game)
    with pytest.raises(InputError, match=r"link\.json is one of this command's inputs"):
        check_files(FILES, declared(game=str(game), out=str(link)))
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "x.mcap").write_text("")
    into = tmp_path / "into"
    into.symlink_to(bag)
    args = declared(folder=str(bag), new=str(into / "sub"))
    with pytest.raises(InputError, match=r"NEW: .*into/sub is inside the input folder"):
        check_files(FILES, args)
    args = declared(folder=str(bag), new=None)
    check_files(FILES, args)  # the default beside the input: bag-new
    assert args.new == f"{bag}-new"
    args = declared(folder=str(bag), new=None, out=f"{bag}-new/s.json")
    with pytest.raises(InputError, match=r"--out: .*s\.json is inside NEW"):
        check_files(FILES, args)
