"""Finished parts of a study, kept so that an interrupted ``tooluse-eval`` run resumes.

Parts live under ``<out>/<task>/.partial/<key>/<name>.pkl``. The key hashes the options every part
depends on (task, budget scale), the contents of the task's networks (``models_dir()``) and of
the package's code and of the configs the study reads (``config_dir()``, each file named
``configs/<path>`` whichever folder holds them; but :data:`PRESENTATION`, the report writer): retrained
models, a changed config or changed code start afresh, a reworded report does not. Contents, not
modification times: a fresh clone of a commit whose parts were committed resumes them. Each
part's name says what else it depends on (method, plan seed, reading, episode count, disturbance
seed), so adding a sweep or more plan seeds to a finished study computes only what is new.
"""
from __future__ import annotations

import hashlib
import json
import pickle
from pathlib import Path


CRASHED = "crashed"
"""The key a part's value (a dict) sets to True when its computation crashed (a killed worker, a lost
process pool): such a value is returned to the run but never saved, so the next run computes it again."""


def lasting(value) -> bool:
    """Whether a computed value is kept as a part: anything but a crash (:data:`CRASHED`)."""
    return not (isinstance(value, dict) and value.get(CRASHED, False))


PRESENTATION = {(Path(__file__).resolve().parent / "report.py").resolve()}
"""Code that only writes reports from finished results: editing it keeps the parts."""


def sources_digest() -> str:
    """SHA-1 of the package's code and the configs (``config_dir()``), in the order of their names: each
    file's name (``maniskill_tooluse/...`` and ``configs/...``, relative as in the repository) then its
    bytes. For the repository's own ``configs/`` this is the digest the key has always had, so studies
    keep resuming; ``$TOOLUSE_CONFIG_DIR`` makes its YAML files count instead."""
    from ..config import config_dir

    package = Path(__file__).resolve().parents[1]
    configs = Path(config_dir()).resolve()
    files = [(str(f.relative_to(package.parent)), f) for f in package.rglob("*.py") if f.resolve() not in PRESENTATION]
    files += [(str(Path("configs") / f.relative_to(configs)), f) for f in configs.rglob("*.yaml")]
    sources = hashlib.sha1()
    for name, f in sorted(files, key=lambda nf: Path(nf[0])):   # Path order (by parts), as the paths were sorted
        sources.update(name.encode() + f.read_bytes())
    return sources.hexdigest()


class Parts:
    def __init__(self, out_dir: Path, options: dict, *, quiet: bool = False):
        from ..metric.train import models_dir

        stamp = sorted((str(p.relative_to(models_dir())), hashlib.sha1(p.read_bytes()).hexdigest())
                       for p in (models_dir() / options["task"]).rglob("*.pt"))
        key = json.dumps([options, stamp, sources_digest()], sort_keys=True, default=str)
        self.dir = Path(out_dir) / ".partial" / hashlib.sha1(key.encode()).hexdigest()[:12]
        self.quiet = quiet
        self.computed: list[str] = []     # names computed (not resumed) by this object, in order

    def path(self, name: str) -> Path:
        return self.dir / f"{name}.pkl"

    def has(self, name: str) -> bool:
        return self.load(name, _missing := object()) is not _missing

    def load(self, name: str, default=None):
        """The saved part, or ``default`` when it is missing or unreadable (a truncated write)."""
        path = self.path(name)
        if not path.exists():
            return default
        try:
            with open(path, "rb") as f:
                return pickle.load(f)
        except Exception:   # noqa: BLE001 — a truncated part is recomputed
            return default

    def save(self, name: str, value) -> bool:
        """Save ``value`` as the part ``name`` (atomically) unless it is a crash; whether it was saved."""
        if not lasting(value):
            return False
        self.dir.mkdir(parents=True, exist_ok=True)
        path = self.path(name)
        tmp = path.with_suffix(".tmp")
        with open(tmp, "wb") as f:
            pickle.dump(value, f)
        tmp.replace(path)
        return True

    def get(self, name: str, compute):
        """The saved part ``name``, else ``compute()``, saved under that name (unless it crashed)."""
        missing = object()
        value = self.load(name, missing)
        if value is not missing:
            if not self.quiet:
                print(f"resumed     {name} from {self.path(name)}", flush=True)
            return value
        value = compute()
        if self.save(name, value):
            self.computed.append(name)
        return value
