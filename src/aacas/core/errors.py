"""Exceptions raised for bad input; the CLI turns them into one-line messages."""

from __future__ import annotations


class AacasError(Exception):
    """Base class for errors a user can fix (bad config, missing file, ...)."""


class ConfigError(AacasError, ValueError):
    """A configuration value is invalid; the message names the field and the value."""


class ComponentError(AacasError):
    """A component misbehaved as it ran; the message names it, its class and what it gave.

    It raised, or gave values of the wrong type or shape, or values that are not finite.
    """


def first_line(exc: BaseException) -> str:
    """``Class: first line of the message`` (just the class where there is no message)."""
    text = str(exc).strip().splitlines()
    return f"{exc.__class__.__name__}: {text[0]}" if text else exc.__class__.__name__
