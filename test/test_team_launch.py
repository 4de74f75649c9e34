"""``scripts/team_launch.py --record BAG --jobs N``: a team solved, run and recorded.

The script solves the regions of a world in at most ``--jobs`` processes, records every
topic of the team with the project's recorder (nobody types the drones' topics), and
the bag's report states the team's composed bound and every drone by name.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from test_team import TEAM_BOUND, check_report, solved_regions

ROOT = Path(__file__).resolve().parents[1]
STEPS = 20


def test_team_launch_records_the_team_for_a_report_that_names_every_drone(
    node_env: dict[str, str], tmp_path: Path
) -> None:
    world, regions = solved_regions(tmp_path)
    bag = tmp_path / "bags" / "team"  # its folder made by the script
    out = tmp_path / "run"
    command = [sys.executable, str(ROOT / "scripts" / "team_launch.py"), str(world)]
    command += ["--steps", str(STEPS), "--jobs", "1", "--record", str(bag), "--out", str(out)]
    command += ["--policy", "random"]
    done = subprocess.run(
        command, capture_output=True, text=True, env=node_env, timeout=600, check=False
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"recorded the team into {bag}" in done.stdout
    for name, r in regions.items():
        assert f"drone_{name}: region {name} ({r['cells']} cells), G p{r['k_star']}" in done.stdout
    assert (bag / "metadata.yaml").is_file()
    check_report(bag, list(regions), node_env, tmp_path, bound=TEAM_BOUND[world])
    # the recorder took the team's topics: the regions and every drone's six
    topics = json.loads((tmp_path / "report" / "summary.json").read_text())["messages"]
    assert "/surveillance/team/regions" in topics
    assert {t.split("/")[1] for t in topics if t.startswith("/drone_")} == {
        f"drone_{r}" for r in regions
    }


def test_team_launch_refuses_bad_jobs_and_an_existing_bag_in_one_line(
    node_env: dict[str, str], tmp_path: Path
) -> None:
    script = [sys.executable, str(ROOT / "scripts" / "team_launch.py"), str(tmp_path / "w.yaml")]
    for extra, expected in (
        (["--jobs", "0"], "--jobs: expected a positive number"),
        (["--record", str(tmp_path)], "--record: " + str(tmp_path) + " exists already"),
    ):
        done = subprocess.run(
            [*script, *extra], capture_output=True, text=True, env=node_env, check=False
        )
        assert done.returncode == 2 and expected in done.stderr, done.stderr
