"""Belief abstraction (Section III): partitions, α and γ, and the abstract game α_Q(G).

- :mod:`.partition`: abstraction partitions Q, abstract beliefs, α and γ;
- :mod:`.abstract_game`: the reachable part of α_Q(G) as arrays;
- :mod:`.explore`: building it (:func:`~.explore.build_abstract_game`), small games a
  frontier at a time in numpy;
- :mod:`.compiled_explorer`: large games one state at a time, compiled and resumable;
- :mod:`.reference`: the plain-Python reference builder the explorers are tested against.
"""
