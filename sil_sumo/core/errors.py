"""Errors that the CLI reports as a one-line message with exit code 2 (no traceback)."""
from __future__ import annotations


class SilSumoError(Exception):
    """Base class of user-facing errors (bad scenario file, bad rule file, bad task folder...)."""


class ScenarioError(SilSumoError):
    """A scenario definition is invalid; the message names the file and the key."""
