"""Errors a user can cause; every front end turns them into a clear message."""


class InvalidInput(ValueError):
    """Bad user input: an unknown name, a value out of range, a NaN."""
