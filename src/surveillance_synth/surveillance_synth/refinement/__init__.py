"""Counterexample-guided refinement of the abstraction partition (Sections IV and V).

- :mod:`.propagation`: forward belief propagation over an abstract counterexample
  (Algorithm 1 on trees, the graph D of Algorithm 3 on graphs);
- :mod:`.safety`: spurious leaves of the counterexample tree and backward partition
  splitting (Algorithm 2);
- :mod:`.liveness`: lasso search in D and splitting along the lasso and its prefix;
- :mod:`.counterexample_analysis`: the analysis of one abstract counterexample,
  conjunctions and the general case (Section V-C): safety first, then liveness, then a
  node whose concrete belief is strictly smaller than its abstract one; and the
  refinement it gives.
"""
