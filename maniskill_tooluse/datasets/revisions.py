"""Shipped files as they were at a git revision: the before of a report's before/after table
(``tooluse-label --summary --compare REV``, ``tooluse-train --report --compare REV``)."""
from __future__ import annotations

import subprocess
from pathlib import Path

from ..config import REPO_ROOT


def check_revision(rev: str, option: str = "--compare") -> None:
    """A ValueError naming ``option`` unless ``rev`` names a commit of the repository."""
    r = subprocess.run(["git", "-C", str(REPO_ROOT), "rev-parse", "--verify", f"{rev}^{{commit}}"],
                       capture_output=True, timeout=60)
    if r.returncode != 0:
        raise ValueError(f"{option}: {rev!r} is not a git revision of {REPO_ROOT}")


def file_at(rev: str, path: Path) -> bytes | None:
    """The bytes of the repository's file ``path`` committed at ``rev``; None where it did not exist
    (or ``path`` lies outside the repository)."""
    try:
        rel = Path(path).resolve().relative_to(REPO_ROOT)
    except ValueError:
        return None
    r = subprocess.run(["git", "-C", str(REPO_ROOT), "show", f"{rev}:{rel.as_posix()}"], capture_output=True, timeout=60)
    return r.stdout if r.returncode == 0 else None
