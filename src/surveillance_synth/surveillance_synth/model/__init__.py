"""The paper's model (Section II): games, belief sets, specifications, grid worlds.

- :mod:`.game`: the surveillance game structure G (Section II-A, CONTRACT §1);
- :mod:`.belief`: the belief-set game G_belief (Section II-B) on bitsets;
- :mod:`.spec`: GR(1) specifications over surveillance predicates (Section II-C);
- :mod:`.gridworld`: a map of free cells made a game (line of sight, moves);
- :mod:`.bitset`, :mod:`.packed`: sets of locations as ints and as packed word rows;
- :mod:`.arrays`: the numpy array types (``Mask``, ``Ints``, ``Index``) of the core.
"""
