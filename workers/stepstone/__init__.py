"""Stepstone: continuation methods for adapting simulated walking skills."""

__version__ = "0.1.0"
