"""Benchmark harness for imitation and inverse reinforcement learning (SOLO-IRL, Table 1 and beyond)."""

__version__ = "0.1.0"
