"""m = 0 costs nothing: the abstract game's build over singletons, the loop that counts cells.

Case 2 (``G p30``) and case 1 (``G p6``), best of 3, compiled and frontier builders.
Run it on two trees alternately for a ratio (bench/detector.md):
``PYTHONPATH=<tree>/src/surveillance_synth:<tree>/src/surveillance_msgs_py
.venv/bin/python scripts/bench_cell_count.py``.
"""

import time
from pathlib import Path

from surveillance_synth.abstraction.explore import build_abstract_game
from surveillance_synth.abstraction.partition import Partition
from surveillance_synth.formats.world_file import load_world
from surveillance_synth.model.spec import parse_spec
from surveillance_synth.solve.solved_game import safety_allowance

WORLDS = Path(__file__).resolve().parents[1] / "src/surveillance_synth/surveillance_synth/worlds"

for name, spec in (("case2.yaml", "G p30"), ("case1.yaml", "G p6")):
    game = load_world(WORLDS / name).to_game()
    part = Partition.singletons(game.n_target)
    allowance = safety_allowance(game, parse_spec(spec))
    build_abstract_game(game, part, compiled=True, allowance=allowance)  # numba warm-up
    best = {}
    for compiled in (True, False):
        times = []
        for _ in range(3):
            start = time.perf_counter()
            built = build_abstract_game(game, part, compiled=compiled, allowance=allowance)
            times.append(time.perf_counter() - start)
        best[compiled] = (round(min(times), 3), built.n_target_states)
    print(name, spec, "compiled", best[True], "frontier", best[False])
