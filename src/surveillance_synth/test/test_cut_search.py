"""The search among cuts (model/cuts.py, check/cut_search.py, ``regions --count N --kstar``):
candidates that are cuts, a bound that never gets worse with one more drone, and a chosen
bound whose proofs ``verify`` accepts."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from surveillance_synth.check.cut_search import Settings, search_cuts
from surveillance_synth.formats.world_file import World, load_world, parse_world
from surveillance_synth.model.cuts import (
    Geometry,
    adjacent,
    candidates,
    components,
    guard_cut,
    make_cut,
    merged_cuts,
    metis_cut,
    recut_cuts,
    split_cuts,
    split_merge_cuts,
)
from surveillance_synth.model.region import propose_regions, team_bound
from synth_testlib import HALL_MAP, run_cli

TAIL = """\
target: {speed: 2, may_stay: true}
sensor: {range: 4}
"""


def hall() -> World:
    return parse_world(HALL_MAP + TAIL, "hall.yaml")


def is_cut(geo: Geometry, regions: tuple[frozenset[int], ...]) -> bool:
    """Every free cell in exactly one region, and every region connected."""
    cells = sorted(c for r in regions for c in r)
    connected = all(len(components(geo.adjacency, geo.vertices(r))) == 1 for r in regions)
    return cells == sorted(geo.free) and connected


def test_every_candidate_is_a_cut_of_connected_regions_and_the_seed_decides() -> None:
    geo = Geometry(hall().grid)
    for count in (2, 3, 4):
        cuts = candidates(geo, count, seed=0, seeds=2)
        assert cuts, count
        assert [c.key() for c in cuts] == [c.key() for c in candidates(geo, count, 0, 2)]
        assert len({c.key() for c in cuts}) == len(cuts)  # no cut twice
        for cut in cuts:
            assert len(cut.regions) <= count, cut.how
            assert is_cut(geo, cut.regions), cut.how
    # the view-weighted METIS and the guards are other cuts than METIS's plain one
    plain = metis_cut(geo, 3, 0, 30, weighted=False)
    assert {metis_cut(geo, 3, 0, 30, weighted=True).key(), guard_cut(geo, 3).key()} - {plain.key()}


def test_the_plain_metis_candidate_is_the_one_cut_regions_proposes() -> None:
    grid = hall().grid
    geo = Geometry(grid)
    for count in (2, 3):
        for seed in (0, 5):
            proposed = propose_regions(grid, count, seed)
            assert metis_cut(geo, count, seed, 30, weighted=False).regions == tuple(
                proposed.values()
            )


def test_merges_and_splits_change_the_count_by_one_and_stay_cuts() -> None:
    geo = Geometry(hall().grid)
    finer = metis_cut(geo, 4, 0, 30, weighted=False)
    merged = merged_cuts(geo, finer, 3)
    assert merged
    for cut in merged:
        assert len(cut.regions) == 3 and is_cut(geo, cut.regions)
        # two regions of the finer cut became one, the others stayed
        assert len(set(cut.regions) & set(finer.regions)) == 2
    twice = merged_cuts(geo, finer, 2)
    assert len(twice) == 1 and len(twice[0].regions) == 2 and is_cut(geo, twice[0].regions)
    coarse = make_cut("two", metis_cut(geo, 2, 0, 30, weighted=False).regions)
    splits = split_cuts(geo, coarse, 0)
    assert splits
    for cut in splits:
        assert len(cut.regions) == 3 and is_cut(geo, cut.regions)
        assert len(set(cut.regions) & set(coarse.regions)) == 1


def test_a_local_move_splits_the_worst_region_and_merges_the_cheapest_pair() -> None:
    geo = Geometry(hall().grid)
    cut = metis_cut(geo, 3, 0, 30, weighted=False)
    # the worst region: one whose two others share a border (so they can merge)
    worst = next(
        i for i in range(3) if adjacent(geo, *(r for k, r in enumerate(cut.regions) if k != i))
    )
    ks = [7 if i == worst else 1 + i for i in range(3)]
    moves = split_merge_cuts(geo, cut, ks, 3, 0)
    assert moves
    for move in moves:
        assert len(move.regions) == 3 and is_cut(geo, move.regions)
    # the first move splits the worst region: none of its regions holds all of it
    first = moves[0]
    assert not any(cut.regions[worst] <= r for r in first.regions)
    assert f"region {worst} split" in first.how
    # with fewer regions than drones a move only splits
    grown = split_merge_cuts(geo, cut, ks, 4, 0)
    assert grown and all(len(m.regions) == 4 and is_cut(geo, m.regions) for m in grown)
    assert split_merge_cuts(geo, cut, [1, 1, 1], 3, 0) == []  # nothing to gain below K 1


def test_a_recut_joins_regions_and_cuts_them_again_into_as_many() -> None:
    geo = Geometry(hall().grid)
    cut = metis_cut(geo, 4, 0, 30, weighted=False)
    moves = recut_cuts(geo, cut, [1, 5, 2, 1], 0)
    assert moves and cut.key() not in {m.key() for m in moves}
    for move in moves:
        assert len(move.regions) == 4 and is_cut(geo, move.regions)
        # the regions outside the joined group are kept as they were
        assert len(set(move.regions) & set(cut.regions)) >= 1


def settings(candidates: int = 2) -> Settings:
    return Settings("G p{K}", 0, 60.0, None, 2 << 30, 1, candidates, seeds=1)


def test_one_more_drone_never_gets_a_worse_bound_and_every_bound_is_proved() -> None:
    world = hall()
    search = search_cuts(world, 4, 0, settings(), None)
    bounds = [search.by_drones[n] for n in (2, 3, 4)]
    assert all(b is not None for b in bounds)
    assert bounds[0] >= bounds[1] >= bounds[2], bounds  # type: ignore[operator]
    best = search.best
    assert best is not None and best.bound == bounds[2]
    assert all(a["proved"] and a["k_upper"] is not None for a in best.answers)
    ks = {str(i): a["k_upper"] for i, a in enumerate(best.answers)}
    assert best.bound == team_bound(ks)
    assert len(best.cut.regions) <= 4 and is_cut(Geometry(world.grid), best.cut.regions)
    # the chain: the search for 4 drones holds the search for 2 and 3, solved alike
    assert search_cuts(world, 3, 0, settings(), None).by_drones == {
        n: search.by_drones[n] for n in (2, 3)
    }
    # every solved candidate's bound is its regions' proved K composed
    for tried in search.tried:
        if tried.status == "solved":
            assert tried.bound == team_bound(
                {str(i): a["k_upper"] for i, a in enumerate(tried.answers)}
            )
    # each cell set was solved once, however many candidates hold it
    regions = [r for t in search.tried if t.status == "solved" for r in t.cut.regions]
    assert len(search.solved) == len(set(regions))


def test_the_verb_writes_the_chosen_cut_with_proofs_verify_accepts(tmp_path: Path) -> None:
    world = tmp_path / "hall.yaml"
    world.write_text(HALL_MAP + TAIL)
    out, proofs = tmp_path / "chosen.yaml", tmp_path / "proofs"
    proofs.mkdir()
    args = ("regions", world, "--count", "3", "--kstar", "--candidates", "2", "--jobs", "2")
    proc = run_cli(*args, "-o", out, "--proof-dir", proofs, "--json")
    assert proc.returncode == 0, proc.stderr
    answer = json.loads(proc.stdout)
    search = answer["search"]
    assert search == json.loads((proofs / "search.json").read_text())
    bounds = [search["bound_by_drones"][n] for n in ("2", "3")]
    assert bounds[0] >= bounds[1] == answer["team_bound"]
    assert search["chosen"] in [c["how"] for c in search["candidates"]]
    written = load_world(out)
    assert sorted(written.regions) == [r["region"] for r in answer["regions"]]
    for r in answer["regions"]:
        k = r["k_upper"]
        ok = run_cli("verify", r["game_file"], r["strategy"]["file"], "--spec", f"G p{k}")
        assert ok.returncode == 0 and ok.stdout.startswith("OK"), ok.stdout + ok.stderr
        if r["k_star"] is not None and k > 1:
            below = ("--spec", f"G p{k - 1}")
            no = run_cli("verify", r["game_file"], r["counterexample"]["file"], *below)
            assert no.returncode == 0 and no.stdout.startswith("OK"), no.stdout + no.stderr
        # the written world's region is the game proved, under its name in the chosen cut
        exported = run_cli("export", out, "--region", r["region"])
        assert json.loads(exported.stdout) == json.loads(Path(r["game_file"]).read_text())
    again = run_cli(*args, "--seed", "0", "--json")
    assert json.loads(again.stdout)["search"]["candidates"] == search["candidates"]
    text = run_cli(*args)
    assert "chosen: " in text.stdout and "best proved bound by drones: 2: " in text.stdout


def test_no_candidates_is_metis_one_cut_of_exactly_n_regions(tmp_path: Path) -> None:
    world = tmp_path / "hall.yaml"
    world.write_text(HALL_MAP + TAIL)
    proc = run_cli("regions", world, "--count", "3", "--kstar", "--candidates", "0", "--json")
    assert proc.returncode == 0, proc.stderr
    answer = json.loads(proc.stdout)
    assert "search" not in answer
    proposed = propose_regions(hall().grid, 3, 0)
    assert [r["cells"] for r in answer["regions"]] == [len(r) for r in proposed.values()]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (("--candidates", "-1"), "--candidates: expected 0 to 1000"),
        (("--candidates", "100000"), "--candidates: expected 0 to 1000"),
        (("--search-time", "-1"), "--search-time: expected a positive number"),
        (("--search-time", "nan"), "--search-time: expected a positive number"),
        (("--count", "0"), "--count: expected 1 to"),
        (("--count", "2", "--seed", "-3"), "--seed: expected an integer"),
    ],
)
def test_hostile_search_options_are_one_line(
    args: tuple[str, ...], expected: str, tmp_path: Path
) -> None:
    world = tmp_path / "hall.yaml"
    world.write_text(HALL_MAP + TAIL)
    base = ("--count", "2") if "--count" not in args else ()
    proc = run_cli("regions", world, "--kstar", *base, *args)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert expected in proc.stderr and proc.stderr.count("\n") == 1
