"""Durable files: crash-safe whole-file writes and throttled appends. A leaf: it imports nothing of the project.

>>> from durable import atomic_write_text, Appender
"""
from durable.appender import FLUSH_EVERY_S, SYNC_EVERY_S, Appender
from durable.atomic import DIR_MODE, FILE_MODE, atomic_write_text, ensure_private_dir

__all__ = ["Appender", "DIR_MODE", "FILE_MODE", "FLUSH_EVERY_S", "SYNC_EVERY_S", "atomic_write_text",
           "ensure_private_dir"]
