"""What every stage's outputs share: one writer per output (advisory locks) and atomic replacement
(:mod:`.files`, nothing but the standard library, so any stage may import it); and the label datasets'
paths, columns, provenance and reading (:mod:`.labels`, imported on its own: it needs pyarrow)."""
from .files import (OutputLock, OutputLocked, atomic_write, atomic_write_bytes, atomic_write_text, is_locked,
                    lock_path, locked, read_holder, write_failure_note)

__all__ = ["OutputLock", "OutputLocked", "atomic_write", "atomic_write_bytes", "atomic_write_text", "is_locked",
           "lock_path", "locked", "read_holder", "write_failure_note"]
