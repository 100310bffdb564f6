"""Converters: each turns one kind of source into a state-only LeRobot v3.0 dataset."""
