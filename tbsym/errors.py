"""User-facing errors.

Anything the user can fix (a bad case file, a bad parameter) raises :class:`InputError`; the CLI
prints its message on one line and exits with 2. The error and the checks that raise it are one
family, in :mod:`tbsym.validation`; this module keeps the names it has always offered.
"""

from tbsym.validation import InputError, positive_finite, require

__all__ = ["InputError", "positive_finite", "require"]
