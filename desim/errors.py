"""The one exception class for everything a user can cause."""

from __future__ import annotations

__all__ = ["DesimError"]


class DesimError(Exception):
    """A problem in user input (scenario, study, model file, command line).

    The message is one line that names the file, the key and the rule; the command line prints it
    as it is and exits with status 2.
    """
