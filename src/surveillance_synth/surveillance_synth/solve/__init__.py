"""Solving one abstract game (Section V-C): the GR(1) game, its fixpoints, strategies.

- :mod:`.solved_game`: α_Q(G) and a spec as a GR(1) game graph; solving; strategy extraction;
- :mod:`.gr1`: attractors and the GR(1) fixpoints for both players on explicit graphs;
- :mod:`.strategy`: strategies as Mealy machines over abstract beliefs (CONTRACT §4);
- :mod:`.antichains`: the exact belief-set game on downward-closed families of beliefs
  (Sections II-B and V), beside the abstraction.
"""
