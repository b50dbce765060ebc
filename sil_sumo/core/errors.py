"""The project's exceptions: one root, ``SilSumoError``, which the CLI reports as a one-line
message with exit code 2 (no traceback).

Subclasses that older callers caught by a builtin type keep it as a second base
(``converters.errors.DatasetError`` is a ``ValueError``, ``NetconvertError`` a ``RuntimeError``).
"""
from __future__ import annotations


class SilSumoError(Exception):
    """Base class of the project's errors (bad scenario file, bad rule file, bad task folder...)."""


class ScenarioError(SilSumoError):
    """A scenario definition is invalid; the message names the file and the key."""


class EpisodeError(SilSumoError):
    """An episode could not go on from where it stands: a failure of that episode (a batch
    records it as the episode's own, ``CAUSE_EPISODE``), not of its input files."""


class NoEntryGapError(EpisodeError, RuntimeError):
    """No lane has a free gap to put the AV in at the drawn start time (strict protocol): the
    gym environment draws the next start; a batch records the episode as failed."""
