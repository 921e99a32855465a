"""User-facing errors of symflex.

Every error a user can cause (a malformed model file, an unknown word, an
impossible request) is a :class:`SymflexError`. It names the *source* (a file
path, or ``"api"``), the *item* at fault and the *fix*, so that the command
line can print it as one line and exit with status 2.
"""

from __future__ import annotations


class SymflexError(Exception):
    """An error caused by the user's input, reported as one line.

    Parameters
    ----------
    message : str
        What is wrong.
    source : str
        The file the input came from, or ``"api"``.
    item : str
        The item at fault, e.g. ``"joint 'j2'"`` or ``"bodies.rod.length"``.
    fix : str
        What the user should do about it.
    """

    def __init__(self, message: str, *, source: str = "api", item: str = "", fix: str = ""):
        super().__init__(message)
        self.message = message
        self.source = source
        self.item = item
        self.fix = fix

    def with_source(self, source: str) -> "SymflexError":
        """Return a copy of this error attributed to ``source``."""
        return type(self)(self.message, source=source, item=self.item, fix=self.fix)

    def __str__(self) -> str:
        parts = [self.source]
        if self.item:
            parts.append(self.item)
        text = ": ".join(parts) + ": " + self.message
        if self.fix:
            text += f" (fix: {self.fix})"
        return text


class SymflexWarning(UserWarning):
    """Something the user should know that does not stop the work (printed as one line by the CLI)."""


class ModelError(SymflexError):
    """The model description is malformed or inconsistent."""


class ModeError(SymflexError):
    """A mode-shape request cannot be met (unknown BC, too many modes, ...)."""


class SimulationError(SymflexError):
    """The integrator failed or the initial values are inconsistent."""


class StudyError(SymflexError):
    """A study request is malformed."""


class CacheWarning(SymflexWarning):
    """A cache entry (a study run, a compiled library) could not be used and is computed again."""
