"""Project exception classes."""


class SafeHRIError(Exception):
    """Base class of every error this package raises on purpose."""


class InvalidLimitsError(SafeHRIError, ValueError):
    """A limits record is inconsistent (shapes, ordering, NaN)."""


class InvalidActionError(SafeHRIError, ValueError):
    """An action has the wrong shape or holds NaN/inf."""


class InvalidConstraintError(SafeHRIError, ValueError):
    """A constraint object was given parameters outside their meaning (negative energy, ...)."""
