"""Durable files: crash-safe whole-file writes, appends that reach the disk within a second, and the lock that
tells a file a live process still writes from one a killed process left. A leaf: it imports nothing of the project.

>>> from durable import atomic_write_text, Appender
"""
from durable.appender import FLUSH_EVERY_S, SYNC_EVERY_S, Appender
from durable.atomic import DIR_MODE, FILE_MODE, atomic_write_file, atomic_write_text, ensure_private_dir, temp_files_of
from durable.lock import InUseError, in_use
from durable.syncer import SYNCER, Syncer

__all__ = ["Appender", "DIR_MODE", "FILE_MODE", "FLUSH_EVERY_S", "InUseError", "SYNCER", "SYNC_EVERY_S", "Syncer",
           "atomic_write_file", "atomic_write_text", "ensure_private_dir", "in_use", "temp_files_of"]
