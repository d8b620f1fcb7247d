"""The store's one domain exception, shared by the backends (``sqlite``, ``postgres``) and ``db``."""

from __future__ import annotations

__all__ = ["StoreError"]


class StoreError(ValueError):
    """A store problem the user can fix: the message says what and how."""
