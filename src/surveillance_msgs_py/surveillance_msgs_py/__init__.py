"""Message conventions of the surveillance suite, over common_interfaces only.

Every node imports its topic names, QoS profiles and message converters from here,
so that the simulator, the executor and the tests agree on one vocabulary.
"""
