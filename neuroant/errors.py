"""The one error base class of neuroant.

Every error neuroant raises on bad input is a :class:`NeuroantError`, so a caller (the CLI, a
notebook, a sweep) can catch them all in one place; each subclass also derives from the builtin
it replaced (``ValueError`` for bad values, ``RuntimeError`` for an unavailable backend), so code
written against the builtins keeps working. The message names the bad input.
"""

from __future__ import annotations


class NeuroantError(Exception):
    """Base class of neuroant's errors; the message names the input at fault."""
