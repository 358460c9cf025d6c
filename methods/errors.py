"""Exceptions a method raises while reconstructing; the runner maps them to a record's status.

- :class:`MethodFailed` -> status ``failed`` (the method ran but produced no usable mesh).
- :class:`MethodTimeout` -> status ``timeout`` (the method ran past its time limit).

Bad user input (unknown method id, bad option, unreadable file given by the user) is
:class:`svrbench.datasets.errors.InputError` instead, which stops the whole command.
"""

from __future__ import annotations


class MethodFailed(Exception):
    """A method could not produce a mesh for this input; the message says why (one paragraph)."""


class MethodTimeout(Exception):
    """A method ran past its time limit (seconds in the message) and was killed."""
