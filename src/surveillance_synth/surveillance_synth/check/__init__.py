"""Checking answers independently of the solver, and the least K (Sections II-C, V).

- :mod:`.verify`: a strategy or a counterexample checked on the exact belief-set game;
- :mod:`.kstar`: the least uncertainty bound K, proved both ways.
"""
