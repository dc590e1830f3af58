"""What every stage's outputs share: one writer per output (advisory locks) and atomic replacement
(:mod:`.files`). Uses nothing but the standard library, so any stage may import it."""
from .files import (OutputLock, OutputLocked, atomic_write, atomic_write_bytes, atomic_write_text, is_locked,
                    lock_path, locked, read_holder, write_failure_note)

__all__ = ["OutputLock", "OutputLocked", "atomic_write", "atomic_write_bytes", "atomic_write_text", "is_locked",
           "lock_path", "locked", "read_holder", "write_failure_note"]
