"""ifobench: state-only datasets and a fixed benchmark for imitation learning from observation."""

__version__ = "0.1.0"
