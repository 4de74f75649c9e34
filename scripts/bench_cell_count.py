"""m = 0 costs nothing: the abstract game's build over singletons (the hot loop that now
counts cells) on case 2 and case 1, best of 3, compiled and frontier builders.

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

W = (
    str(Path(__file__).resolve().parents[1] / "src/surveillance_synth/surveillance_synth/worlds")
    + "/"
)
for name, spec in (("case2.yaml", "G p30"), ("case1.yaml", "G p6")):
    g = load_world(W + name).to_game()
    part = Partition.singletons(g.n_target)
    al = safety_allowance(g, parse_spec(spec))
    build_abstract_game(g, part, compiled=True, allowance=al, limit=2_000_000)  # numba warm-up
    best = {}
    for compiled in (True, False):
        ts = []
        for _ in range(3):
            t = time.perf_counter()
            a = build_abstract_game(g, part, compiled=compiled, allowance=al)
            ts.append(time.perf_counter() - t)
        best[compiled] = (round(min(ts), 3), a.n_target_states)
    print(name, spec, "compiled", best[True], "frontier", best[False])
