"""Errors of the command line layer."""

from __future__ import annotations


class UsageError(Exception):
    """A user mistake the CLI reports in one line."""
