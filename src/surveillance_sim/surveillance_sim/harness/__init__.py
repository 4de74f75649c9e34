"""Starting and watching the suite's nodes from outside (the demo, benchmarks, tests)."""
