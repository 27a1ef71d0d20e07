"""Exceptions raised for bad input; the CLI turns them into one-line messages."""

from __future__ import annotations


class AacasError(Exception):
    """Base class for errors a user can fix (bad config, missing file, ...)."""


class ConfigError(AacasError, ValueError):
    """A configuration value is invalid; the message names the field and the value."""
