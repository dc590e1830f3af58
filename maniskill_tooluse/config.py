"""YAML configs, validated on load: every error names the file and the dotted key.

Numbers may be written in SI (``0.055``) or as a quantity with a unit (``5.5 cm``, ``150 g``,
``30 deg``), so the YAML states its units; accessors return SI values (metres, kilograms, radians,
newtons, seconds). Every unit has a dimension (:data:`UNIT_DIMENSION`) and every accessor that reads a
quantity names the dimension it expects (``dim="length"``): ``"3 s"`` where a length belongs is an error
naming the file, the dotted key, the value and the expected units; a bare number is SI. Without ``dim`` a
field takes plain numbers only (counts, fractions, weights). docs/configs.md.

A :class:`ConfigNode` is read through its accessors (``req``, ``opt``, ``node`` …); ``done()`` then
rejects any key that nobody read, so a misspelt key is an error rather than a silently ignored value.
"""
from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any, Iterable

import yaml

REPO_ROOT = Path(__file__).resolve().parents[1]


def config_dir() -> Path:
    """``$TOOLUSE_CONFIG_DIR`` if set, else the repository's ``configs/``."""
    return Path(os.environ.get("TOOLUSE_CONFIG_DIR", REPO_ROOT / "configs"))


def cache_dir() -> Path:
    """Where derived files go (hull OBJs, CoACD decompositions, derived URDFs, numba's cache): outside
    the source tree, ``$TOOLUSE_CACHE_DIR`` or ``~/.cache/maniskill_tooluse``."""
    d = Path(os.environ.get("TOOLUSE_CACHE_DIR", Path.home() / ".cache" / "maniskill_tooluse"))
    d.mkdir(parents=True, exist_ok=True)
    return d


class ConfigError(ValueError):
    """A config file is missing, malformed, or has a wrong/missing/unknown key."""

    def __init__(self, file: str | os.PathLike, key: str, message: str):
        self.file, self.key = str(file), key
        where = f"{file}: key '{key}'" if key else f"{file}"
        super().__init__(f"{where}: {message}")


_DEG = 3.141592653589793 / 180.0
#: unit -> (factor to SI, dimension); the one table of the units a config may use.
_UNIT_TABLE = {
    "m": (1.0, "length"), "cm": (1e-2, "length"), "mm": (1e-3, "length"),
    "kg": (1.0, "mass"), "g": (1e-3, "mass"),
    "rad": (1.0, "angle"), "deg": (_DEG, "angle"),
    "N": (1.0, "force"),
    "s": (1.0, "time"), "ms": (1e-3, "time"),
    "Hz": (1.0, "frequency"),
    "kg/m^3": (1.0, "density"), "g/cm^3": (1000.0, "density"),
    "N*m/rad": (1.0, "angular_stiffness"), "N*m*s/rad": (1.0, "angular_damping"),
    "m/s": (1.0, "speed"), "cm/s": (1e-2, "speed"), "mm/s": (1e-3, "speed"),
    "m/s^2": (1.0, "acceleration"), "mm/s^2": (1e-3, "acceleration"),
    "rad/s": (1.0, "angular_speed"), "deg/s": (_DEG, "angular_speed"),
    "rad/s^2": (1.0, "angular_acceleration"), "deg/s^2": (_DEG, "angular_acceleration"),
    "J": (1.0, "energy"),
}
#: unit -> factor to SI
UNITS = {u: f for u, (f, _) in _UNIT_TABLE.items()}
#: unit -> its dimension
UNIT_DIMENSION = {u: d for u, (_, d) in _UNIT_TABLE.items()}
#: dimension -> its units, SI first. ``None`` (no dimension: counts, fractions, weights, pixels) takes
#: bare numbers only.
DIMENSIONS: dict[str, tuple[str, ...]] = {}
for _u, _d in UNIT_DIMENSION.items():
    DIMENSIONS[_d] = DIMENSIONS.get(_d, ()) + (_u,)
#: Accept any unit (no dimension check); for values whose dimension depends on another key.
ANY_DIM = "any"

_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([A-Za-z][A-Za-z*/^0-9]*)?\s*$")


def _dim_name(d: str | None) -> str:
    if d is None:
        return "a plain number (no unit)"
    name = d.replace("_", " ")
    return f"{'an' if name[0] in 'aeiou' else 'a'} {name}"


def expected_units(dim) -> str:
    """``a length (m, cm, mm)``: what a field of ``dim`` (one dimension or a tuple of them) accepts."""
    dims = dim if isinstance(dim, tuple) else (dim,)
    return " or ".join(_dim_name(d) + (f" ({', '.join(DIMENSIONS[d])})" if d is not None else "") for d in dims)


def parse_quantity(value: Any, dim: Any = ANY_DIM) -> float:
    """SI float from a number or a ``"<number> <unit>"`` string; raises ValueError otherwise.

    ``dim`` is the expected dimension (a key of :data:`DIMENSIONS`, ``None`` for a plain number, a tuple
    of them for either, or :data:`ANY_DIM`): a unit of another dimension is a ValueError naming the value
    and the expected units. A bare number is SI whatever the dimension."""
    if isinstance(value, bool):
        raise ValueError(f"expected a number, got {value!r}")
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        m = _QUANTITY.match(value)
        if m:
            unit = m.group(2)
            if unit is None:
                return float(m.group(1))
            if unit in UNITS:
                if dim != ANY_DIM and UNIT_DIMENSION[unit] not in (dim if isinstance(dim, tuple) else (dim,)):
                    raise ValueError(f"{value!r} is {_dim_name(UNIT_DIMENSION[unit])}; expected {expected_units(dim)}")
                return float(m.group(1)) * UNITS[unit]
            raise ValueError(f"unknown unit {unit!r} in {value!r}; known units: {', '.join(UNITS)}")
    raise ValueError(f"expected a number or '<number> <unit>', got {value!r}")


class ConfigNode:
    """A mapping from a YAML file with typed, validated accessors."""

    def __init__(self, data: Any, file: str | os.PathLike, path: str = ""):
        if not isinstance(data, dict):
            raise ConfigError(file, path, f"expected a mapping, got {type(data).__name__}")
        self.data, self.file, self.path = data, str(file), path
        self._read: set[str] = set()

    # --- helpers ----------------------------------------------------------------------------
    def key(self, k: str) -> str:
        return f"{self.path}.{k}" if self.path else k

    def error(self, k: str, message: str) -> ConfigError:
        return ConfigError(self.file, self.key(k) if k else self.path, message)

    def __contains__(self, k: str) -> bool:
        return k in self.data

    def keys(self) -> list[str]:
        return list(self.data)

    def _convert(self, k: str, v: Any, kind, choices, lo, hi, length, dim=None):
        try:
            if kind is float:
                out = parse_quantity(v, dim)
            elif kind is int:
                if isinstance(v, bool) or not isinstance(v, int):
                    raise ValueError(f"expected an integer, got {v!r}")
                out = v
            elif kind is bool:
                if not isinstance(v, bool):
                    raise ValueError(f"expected true or false, got {v!r}")
                out = v
            elif kind is str:
                if not isinstance(v, str):
                    raise ValueError(f"expected a string, got {v!r}")
                out = v
            elif kind == "vec":
                if not isinstance(v, (list, tuple)):
                    raise ValueError(f"expected a list of numbers, got {v!r}")
                if length is not None and len(v) != length:
                    raise ValueError(f"expected {length} numbers, got {len(v)}")
                if isinstance(dim, list):
                    if len(dim) != len(v):
                        raise ValueError(f"expected {len(dim)} numbers, got {len(v)}")
                    out = [parse_quantity(x, d) for x, d in zip(v, dim)]
                else:
                    out = [parse_quantity(x, dim) for x in v]
            elif kind == "strs":
                if not isinstance(v, (list, tuple)) or not all(isinstance(x, str) for x in v):
                    raise ValueError(f"expected a list of strings, got {v!r}")
                out = list(v)
            elif kind is Any:
                out = v
            else:
                raise TypeError(f"unsupported config kind {kind!r}")
        except ValueError as e:
            raise self.error(k, str(e)) from None
        if choices is not None:
            vals = out if isinstance(out, list) else [out]
            for x in vals:
                if x not in choices:
                    raise self.error(k, f"{x!r} is not allowed; allowed: {', '.join(map(str, choices))}")
        for x in out if isinstance(out, list) else [out]:
            if lo is not None and isinstance(x, (int, float)) and x < lo:
                raise self.error(k, f"{x!r} is below the minimum {lo}")
            if hi is not None and isinstance(x, (int, float)) and x > hi:
                raise self.error(k, f"{x!r} is above the maximum {hi}")
        return out

    # --- accessors --------------------------------------------------------------------------
    def req(self, k: str, kind=float, *, choices: Iterable | None = None, min=None, max=None, length=None,
            dim=None):
        """A required value of ``kind`` (float, int, bool, str, "vec", "strs" or Any).

        ``dim``: the dimension of a float or of a "vec"'s numbers (a key of :data:`DIMENSIONS`; a list
        gives one per element); ``None``, the default, takes plain numbers only. A unit of another
        dimension is an error naming the file, the key, the value and the expected units."""
        self._read.add(k)
        if k not in self.data:
            raise self.error(k, "is missing")
        return self._convert(k, self.data[k], kind, choices, min, max, length, dim)

    def opt(self, k: str, default, kind=float, *, choices: Iterable | None = None, min=None, max=None, length=None,
            dim=None):
        """An optional value; ``default`` when absent."""
        self._read.add(k)
        if k not in self.data or self.data[k] is None:
            return default
        return self._convert(k, self.data[k], kind, choices, min, max, length, dim)

    def range(self, k: str, dim=None) -> tuple[float, float]:
        """A ``[low, high]`` pair of ``dim`` with low <= high."""
        lo, hi = self.req(k, "vec", length=2, dim=dim)
        if lo > hi:
            raise self.error(k, f"range [{lo}, {hi}] has low > high")
        return lo, hi

    def node(self, k: str, optional: bool = False) -> "ConfigNode | None":
        self._read.add(k)
        if k not in self.data:
            if optional:
                return None
            raise self.error(k, "is missing")
        return ConfigNode(self.data[k], self.file, self.key(k))

    def nodes(self, k: str) -> list["ConfigNode"]:
        """A list of mappings."""
        self._read.add(k)
        v = self.data.get(k)
        if not isinstance(v, list):
            raise self.error(k, "expected a list of mappings")
        return [ConfigNode(x, self.file, f"{self.key(k)}[{i}]") for i, x in enumerate(v)]

    def done(self) -> None:
        """Raise on keys that were never read (misspelt or unsupported)."""
        extra = [k for k in self.data if k not in self._read]
        if extra:
            known = ", ".join(sorted(self._read)) or "(none)"
            raise self.error(extra[0], f"is not a known key here; known keys: {known}")


def load_yaml(path: str | os.PathLike) -> ConfigNode:
    """Parse a YAML file into a :class:`ConfigNode` (ConfigError if missing or malformed)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(path, "", "file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(path, "", f"is not valid YAML: {e}") from None
    return ConfigNode(data if data is not None else {}, path)


#: The version of every task's gymnasium id (``TapePulling-v1``).
TASK_ENV_VERSION = "v1"


def task_names() -> list[str]:
    """Canonical task names (CamelCase) of ``configs/tasks/<snake_case>.yaml``, e.g. ``TapePulling``."""
    return sorted("".join(w.capitalize() for w in stem.split("_")) for stem in available("tasks"))


def canonical_task(name: str) -> str:
    """A task's canonical name from any of its forms, ``TapePulling``, ``tape_pulling`` or
    ``TapePulling-v1`` (every command takes all three); a KeyError lists the allowed names otherwise.
    Another version (``TapePulling-v2``) is no task of ours."""
    names = task_names()
    base, sep, version = str(name).partition("-")
    if sep and version != TASK_ENV_VERSION:
        raise KeyError(f"unknown task {name!r}; allowed: {', '.join(names)} (each also as <name>-{TASK_ENV_VERSION})")
    stem = re.sub(r"(?<!^)(?=[A-Z])", "_", base).lower().replace("__", "_")
    for n in names:
        if re.sub(r"(?<!^)(?=[A-Z])", "_", n).lower() == stem:
            return n
    raise KeyError(f"unknown task {name!r}; allowed: {', '.join(names)}")


def task_config_path(name: str) -> Path:
    """``configs/tasks/<snake_case>.yaml`` of a task in any of its forms."""
    return config_dir() / "tasks" / (re.sub(r"(?<!^)(?=[A-Z])", "_", canonical_task(name)).lower() + ".yaml")


def available(kind: str) -> list[str]:
    """Names of the configs in ``configs/<kind>/`` (e.g. kind='tools')."""
    d = config_dir() / kind
    return sorted(p.stem for p in d.glob("*.yaml")) if d.is_dir() else []


def load_named(kind: str, name: str) -> ConfigNode:
    """``configs/<kind>/<name>.yaml``; an unknown name lists the allowed ones."""
    names = available(kind)
    if name not in names:
        singular = kind[:-1] if kind.endswith("s") else kind
        raise KeyError(f"unknown {singular} {name!r}; allowed: {', '.join(names) or '(none)'}")
    return load_yaml(config_dir() / kind / f"{name}.yaml")


#: Exceptions that mean "the user asked for something wrong" (unknown names, bad values, missing files):
#: command-line tools print them in one line and exit with code 2, without a traceback.
#: A folder that is a file, or a file nobody may write, is the user's to fix too. A second writer of a
#: locked output (datasets/files.py's OutputLocked) is a FileExistsError.
USER_ERRORS = (KeyError, ValueError, ConfigError, FileNotFoundError, FileExistsError, PermissionError,
               IsADirectoryError, NotADirectoryError)

#: Longest message :func:`user_error` prints (a child process's output can be long).
MAX_ERROR_CHARS = 1500


def user_error(prog: str, exc: BaseException) -> int:
    """Print ``<prog>: error: <message>`` to stderr, on one line, and return the exit code 2."""
    import sys

    msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
    msg = " | ".join(ln.strip() for ln in str(msg).splitlines() if ln.strip()) or type(exc).__name__
    if len(msg) > MAX_ERROR_CHARS:
        msg = msg[:MAX_ERROR_CHARS - 3] + "..."
    print(f"{prog}: error: {msg}", file=sys.stderr)
    return 2
