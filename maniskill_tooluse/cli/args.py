"""The argument layer every ``tooluse-*`` command shares: one parser class, bounded types, one task-name
form.

* :class:`Parser` reports every bad argument in one line, ``<prog>: error: <what is wrong>``, exit code 2
  (argparse's own parser prints its usage first), and runs cross-flag checks after parsing.
* Counts are whole numbers from 1 (or 0) to a stated ceiling; floats are finite and in a stated range;
  seeds are in numpy's range [0, 2**32 - 1]; worker counts are at most the machine's cores unless
  ``--force-workers``; task names take every form (``TapePulling``, ``tape_pulling``,
  ``TapePulling-v1``) and come out canonical.
* Ceilings keep memory and time bounded whatever a user types (``--n 1000000000000`` used to allocate
  4 GB before labelling a row). They are :data:`CEILINGS`; ``TOOLUSE_CEILINGS="n=200000,epochs=20000"``
  changes them for one environment (tests lower them).

Nothing here imports a pipeline stage (only ``config``, when a task name is parsed): a command parses
and refuses its arguments before it imports torch, ManiSkill or the labeller, and every stage's command
may use this layer.
"""
from __future__ import annotations

import argparse
import math
import os
import re
import sys
from pathlib import Path
from typing import Callable

#: Largest seed accepted: numpy's legacy seeding (``RandomState``, used by gymnasium and ManiSkill
#: resets) takes [0, 2**32 - 1].
SEED_MAX = 2**32 - 1

#: Ceilings of the counts and scales (name: largest value), each chosen so that the command's memory
#: stays bounded at it (tests/cli/test_ceilings.py measures the ones that hold data in memory).
CEILINGS: dict[str, float] = {
    "n": 100_000,          # dataset rows: every row is held in memory (~1-2 kB each) and saved together
    "epochs": 10_000,      # training epochs (the paper trains 200)
    "runs": 1_000,         # keyframe optimizations per method (the paper: 20)
    "episodes": 10_000,    # disturbed episodes per plan (the paper: 100)
    "record": 100,         # recordings per method (each ~1 MB)
    "replans": 20,
    "budget_scale": 10.0,  # planner populations/iterations x this: 10 = 1000 trajectory candidates
    "plans": 100,          # plans per method of a study (--plans, --plan-seeds; the protocol's: 8)
    "retries": 10,         # retries of a failed request (tooluse-vlm)
    "workers": 64,         # with --force-workers; without it, the machine's cores
}
CEILINGS_ENV = "TOOLUSE_CEILINGS"


class ArgumentError(ValueError):
    """A bad argument found after parsing (a cross-flag rule, an environment variable)."""


def ceiling(name: str) -> float:
    """The ceiling of ``name``: :data:`CEILINGS`, or its override in ``$TOOLUSE_CEILINGS``."""
    text = os.environ.get(CEILINGS_ENV, "").strip()
    if text:
        for item in text.split(","):
            key, sep, value = item.partition("=")
            key = key.strip().replace("-", "_")
            if not sep or key not in CEILINGS:
                raise ArgumentError(f"${CEILINGS_ENV}: expected name=value pairs with names among "
                                    f"{', '.join(CEILINGS)}, got {item.strip()!r}")
            if key == name:
                try:
                    v = float(value)
                except ValueError:
                    v = math.nan
                if not (math.isfinite(v) and v > 0):
                    raise ArgumentError(f"${CEILINGS_ENV}: {key} must be a positive number, got {value!r}")
                return v
    return CEILINGS[name]


def cores() -> int:
    """CPU cores this process may run on (its affinity mask, e.g. under taskset or a container)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):   # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


# --- types ----------------------------------------------------------------------------------
def _typed(fn: Callable, name: str) -> Callable:
    fn.__name__ = name   # argparse names the type in messages of errors it raises itself
    return fn


def _whole(text: str) -> int:
    t = str(text).strip().replace("_", "")
    if not t or not t.lstrip("+-").isdigit():
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}")
    return int(t)


def count(name: str | None = None, minimum: int = 1, maximum: int | None = None) -> Callable[[str], int]:
    """A whole number from ``minimum`` to the ceiling ``name`` (or ``maximum``)."""

    def parse(text: str) -> int:
        v = _whole(text)
        top = int(ceiling(name)) if name is not None else maximum
        if v < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {v}")
        if top is not None and v > top:
            raise argparse.ArgumentTypeError(
                f"must be at most {top}" + (f" (its ceiling; ${CEILINGS_ENV}={name}=<value> raises it)" if name else "")
                + f", got {v}")
        return v

    return _typed(parse, "count")


def seed(text: str) -> int:
    """A seed in numpy's range [0, 2**32 - 1]."""
    v = _whole(text)
    if not 0 <= v <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"must be a seed in [0, {SEED_MAX}] (numpy's range), got {v}")
    return v


seed = _typed(seed, "seed")


def seed_list(name: str = "plans") -> Callable[[str], list[int]]:
    """Seeds as ``0-7``, ``0,3,5`` or a mix (``0-3,8``): each a :func:`seed`, none twice, at most the
    ceiling ``name`` of them, counted before any range is expanded (``0-1000000000`` is refused, not
    listed)."""

    def parse(text: str) -> list[int]:
        ranges = []
        for part in [q.strip() for q in str(text).split(",") if q.strip()]:
            m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
            if m is None or (m.group(2) is not None and int(m.group(2)) < int(m.group(1))):
                raise argparse.ArgumentTypeError(f"must be seeds or ranges such as 0-7, got {part!r}")
            lo, hi = int(m.group(1)), int(m.group(2) or m.group(1))
            if hi > SEED_MAX:
                raise argparse.ArgumentTypeError(f"must be seeds in [0, {SEED_MAX}] (numpy's range), got {hi}")
            ranges.append((lo, hi))
        if not ranges:
            raise argparse.ArgumentTypeError("must name at least one seed, e.g. 0-7")
        total, top = sum(hi - lo + 1 for lo, hi in ranges), int(ceiling(name))
        if total > top:
            raise argparse.ArgumentTypeError(f"must be at most {top} seeds (its ceiling; ${CEILINGS_ENV}={name}=<value> "
                                             f"raises it), got {total}")
        out = [k for lo, hi in ranges for k in range(lo, hi + 1)]
        if len(set(out)) != len(out):
            raise argparse.ArgumentTypeError(f"must list each seed once, got {text!r}")
        return out

    return _typed(parse, "seeds")


def _finite(text: str) -> float:
    try:
        v = float(str(text).strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return v


def real(low: float | None = None, high: float | None = None, *, low_open: bool = False, high_open: bool = False,
         unit: str = "", name: str | None = None) -> Callable[[str], float]:
    """A finite float in [low, high] (``low_open``/``high_open``: the bound itself excluded); ``name``:
    the high bound is that ceiling. ``unit`` is printed after the bounds."""

    def parse(text: str) -> float:
        v = _finite(text)
        hi = ceiling(name) if name is not None else high
        u = f" {unit}" if unit else ""
        if low is not None and (v < low or (low_open and v == low)):
            raise argparse.ArgumentTypeError(f"must be {'above' if low_open else 'at least'} {low:g}{u}, got {text}")
        if hi is not None and (v > hi or (high_open and v == hi)):
            extra = f" (its ceiling; ${CEILINGS_ENV}={name}=<value> raises it)" if name is not None else ""
            raise argparse.ArgumentTypeError(f"must be {'below' if high_open else 'at most'} {hi:g}{u}{extra}, got {text}")
        return v

    return _typed(parse, "number")


def reals(length: int | None = None, what: str = "numbers") -> Callable[[str], list[float]]:
    """Comma-separated finite floats (exactly ``length`` of them when given)."""

    def parse(text: str) -> list[float]:
        parts = [p for p in str(text).split(",") if p.strip()]
        out = []
        for p in parts:
            try:
                out.append(_finite(p))
            except argparse.ArgumentTypeError as e:
                raise argparse.ArgumentTypeError(f"must be comma-separated finite {what}, got {text!r}") from None
        if length is not None and len(out) != length:
            raise argparse.ArgumentTypeError(f"must be {length} comma-separated {what}, got {len(out)}")
        if not out:
            raise argparse.ArgumentTypeError(f"must be comma-separated {what}, got {text!r}")
        return out

    return _typed(parse, "numbers")


def task_name(text: str) -> str:
    """A task in any form (``TapePulling``, ``tape_pulling``, ``TapePulling-v1``) → its canonical name."""
    from ..config import canonical_task

    try:
        return canonical_task(str(text).strip())
    except KeyError as e:
        raise argparse.ArgumentTypeError(e.args[0]) from None


task_name = _typed(task_name, "task")


def existing_file(text: str) -> Path:
    p = Path(text).expanduser()
    if not p.exists():
        raise argparse.ArgumentTypeError(f"no file at {p}")
    if not p.is_file():
        raise argparse.ArgumentTypeError(f"{p} is not a file")
    return p


existing_file = _typed(existing_file, "file")


def output_dir(text: str) -> Path:
    """A folder to write into: it may not exist yet, but nothing on its way may be a file."""
    p = Path(text).expanduser()
    for q in (p, *p.parents):
        if q.exists():
            if not q.is_dir():
                raise argparse.ArgumentTypeError(f"{q} is a file, not a folder")
            if not os.access(q, os.W_OK | os.X_OK):
                raise argparse.ArgumentTypeError(f"{q} is not writable")
            break
    return p


output_dir = _typed(output_dir, "folder")


def existing_dir(text: str) -> Path:
    p = Path(text).expanduser()
    if not p.is_dir():
        raise argparse.ArgumentTypeError(f"no folder at {p}")
    return p


existing_dir = _typed(existing_dir, "folder")


# --- the parser -----------------------------------------------------------------------------
class Parser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors are one line on stderr (exit 2), with checks that look at
    several flags at once (:meth:`check`), run after parsing."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)   # "--over" must not silently mean --overwrite
        super().__init__(*args, **kwargs)
        self._checks: list[Callable] = []

    def error(self, message: str):
        msg = " ".join(str(message).split())
        m = re.match(r"argument (-[\w-]+)(?:/-[\w-]+)*: (.*)$", msg)
        if m:   # "argument --n: must be at least 1" -> "--n must be at least 1"
            flag, rest = m.groups()
            msg = f"{flag} {rest}" if rest.startswith(("must ", "is ")) else f"{flag}: {rest}"
        self.exit(2, f"{self.prog}: error: {msg}\n")

    def check(self, fn: Callable[[argparse.Namespace], str | None]) -> Callable:
        """Register ``fn(args) -> message or None``; a message is an error."""
        self._checks.append(fn)
        return fn

    def parse_args(self, args=None, namespace=None):
        ns = super().parse_args(args, namespace)
        for fn in self._checks:
            try:
                msg = fn(ns)
            except ArgumentError as e:
                msg = str(e)
            if msg:
                self.error(msg)
        return ns

    def given(self, argv: list[str] | None, flag: str) -> bool:
        """Whether ``flag`` appears on the command line (``--flag`` or ``--flag=...``)."""
        argv = sys.argv[1:] if argv is None else argv
        return any(a == flag or a.startswith(flag + "=") for a in argv)


def add_workers(ap: Parser, default: int = 2, what: str = "worker processes") -> None:
    """``--workers`` (at most the machine's cores, default ``min(default, cores)``) and
    ``--force-workers`` (allows up to the ``workers`` ceiling)."""
    ap.add_argument("--workers", type=count(maximum=None), default=min(default, cores()),
                    help=f"{what} (default {min(default, cores())}; at most the {cores()} cores without --force-workers)")
    ap.add_argument("--force-workers", action="store_true",
                    help=f"allow --workers above the machine's cores (up to {int(CEILINGS['workers'])})")

    @ap.check
    def _workers(a):
        top = int(ceiling("workers"))
        if a.workers > top:
            return f"--workers must be at most {top} (its ceiling), got {a.workers}"
        if a.workers > cores() and not a.force_workers:
            return (f"--workers {a.workers} is more than this machine's {cores()} cores; "
                    "pass --force-workers to start them anyway")
        return None


def exclusive(ap: Parser, argv, *flags: str) -> None:
    """Refuse any two of ``flags`` together (checked on the command line, so defaults never count)."""

    @ap.check
    def _exclusive(a):
        given = [f for f in flags if ap.given(argv, f)]
        if len(given) > 1:
            return f"{given[0]} and {given[1]} cannot be used together"
        return None


def requires(ap: Parser, argv, flag: str, *needed: str, because: str = "") -> None:
    """``flag`` needs every one of ``needed`` on the command line."""

    @ap.check
    def _requires(a):
        if ap.given(argv, flag):
            missing = [n for n in needed if not ap.given(argv, n)]
            if missing:
                return f"{flag} needs {' and '.join(missing)}" + (f" ({because})" if because else "")
        return None


def only_with(ap: Parser, argv, flags: tuple[str, ...], mode: str, allowed: tuple[str, ...]) -> None:
    """In ``mode`` (any of ``flags`` given), refuse every option that is not in ``allowed``: an option
    that a mode ignores must not be accepted silently."""

    @ap.check
    def _only(a):
        argv_ = sys.argv[1:] if argv is None else argv
        if not any(ap.given(argv_, f) for f in flags):
            return None
        for tok in argv_:
            if tok.startswith("--"):
                name = tok.split("=", 1)[0]
                if name not in allowed and name not in flags and name != "--no-progress":
                    return f"{name} does not apply to {mode}"
        return None


def add_engine(ap: Parser, argv, what: str = "items") -> None:
    """``--engine local|ray`` (default local), and with ``ray``: ``--address`` (the cluster; default a Ray
    instance on this machine with ``--workers`` CPUs) and ``--chunk`` (``what`` per Ray task)."""
    ap.add_argument("--engine", choices=("local", "ray"), default="local",
                    help="where the work runs: local processes (default) or a Ray cluster (pip install -e '.[ray]')")
    ap.add_argument("--address", help="with --engine ray: the cluster's head, HOST:PORT (what `ray start --head` "
                                      "prints) or auto (default: a Ray instance on this machine with --workers CPUs)")
    ap.add_argument("--chunk", type=count(maximum=100_000), help=f"with --engine ray: {what} per Ray task (default 4)")

    @ap.check
    def _engine(a):
        for flag in ("--address", "--chunk"):
            if ap.given(argv, flag) and a.engine != "ray":
                return f"{flag} applies to --engine ray"
        return None
