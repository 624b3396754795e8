"""Bag tools of the graph: ``replay``, ``record``, ``reindex`` and ``bag_info``."""
