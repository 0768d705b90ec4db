"""How the CLI reports a user's mistake: one line, exit code 2."""

from __future__ import annotations

from pydantic import ValidationError


class UsageError(Exception):
    """A mistake in what the user asked for; reported as one line, exit code 2."""


def validation_message(error: ValidationError) -> str:
    """A pydantic ValidationError as one line naming each offending field."""
    return "; ".join(f"{'.'.join(map(str, e['loc'])) or 'spec'}: {e['msg']}" for e in error.errors())
