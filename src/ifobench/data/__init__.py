"""The data layer: write, describe, verify and load state-only LeRobot v3.0 datasets."""

from ifobench.data.errors import DatasetError
from ifobench.data.loader import Demos, load_demos
from ifobench.data.writer import DatasetWriter, Episode, state_features

__all__ = ["DatasetError", "DatasetWriter", "Demos", "Episode", "load_demos", "state_features"]
