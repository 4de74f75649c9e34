"""Belief abstraction (Section III): partitions, α and γ, and the abstract game α_Q(G).

- :mod:`.partition`: abstraction partitions Q, abstract beliefs, α and γ;
- :mod:`.abstract_game`: the reachable part of α_Q(G), built by its explorers.
"""
