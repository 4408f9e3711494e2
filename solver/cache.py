"""One bounded, thread-safe cache of the compiled functions of each robot.

Building the CasADi functions of a robot (its :class:`~ftplan.solver.kinematics.Kinematics`, the
IPOPT extremum NLP of :mod:`ftplan.solver.bounds`, the margin NLP of
:mod:`ftplan.solver.constraints`, ...) costs milliseconds to seconds; they are kept per robot in
a :class:`RobotCache` and the robots in a least-recently-used table of at most
:data:`MAX_ROBOTS` entries keyed by ``robot.key``, so a service that sees many custom robots holds
a bounded amount of compiled code.  Usage::

    solver = robot_cache(robot).get("extremum_nlp", lambda: build(robot))

Each robot's entry has its own re-entrant lock, held while a missing object is built: two threads
asking for the same object build it once, and a builder may ask the same robot's cache for another
object (the NLPs ask for the kinematics).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterator, MutableMapping
from dataclasses import dataclass
from typing import Any, TypeVar

T = TypeVar("T")

#: most robots whose compiled functions are kept
MAX_ROBOTS = 64


class RobotCache:
    """The compiled objects of one robot, by name (``"kinematics"``, ``"extremum_nlp"``, ...)."""

    def __init__(self, key: Hashable) -> None:
        self.key = key
        self._items: dict[str, Any] = {}
        self._lock = threading.RLock()

    def get(self, name: str, build: Callable[[], T]) -> T:
        """The object ``name``, built by ``build()`` on first use."""
        with self._lock:
            if name not in self._items:
                self._items[name] = build()
            return self._items[name]  # type: ignore[no-any-return]

    def put(self, name: str, value: Any) -> None:
        """Replace the object ``name`` (e.g. a test installs a deliberately failing solver)."""
        with self._lock:
            self._items[name] = value

    def peek(self, name: str) -> Any:
        """The object ``name`` if built, else None."""
        with self._lock:
            return self._items.get(name)

    def drop(self, name: str) -> None:
        """Forget the object ``name`` (rebuilt on next use)."""
        with self._lock:
            self._items.pop(name, None)

    def names(self) -> list[str]:
        with self._lock:
            return list(self._items)


@dataclass(frozen=True)
class CacheInfo:
    """Robots held (``size``), the bound (``max_robots``), and lookups since start (``hits``, ``misses``)."""

    size: int
    max_robots: int
    hits: int
    misses: int


class _Table:
    def __init__(self, bound: int) -> None:
        self.bound = bound
        self.entries: OrderedDict[Hashable, RobotCache] = OrderedDict()
        self.lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def entry(self, key: Hashable) -> RobotCache:
        with self.lock:
            rc = self.entries.get(key)
            if rc is not None:
                self.entries.move_to_end(key)
                self.hits += 1
                return rc
            self.misses += 1
            rc = RobotCache(key)
            self.entries[key] = rc
            while len(self.entries) > self.bound:
                self.entries.popitem(last=False)
            return rc


_TABLE = _Table(MAX_ROBOTS)


def robot_cache(robot: Any) -> RobotCache:
    """The cache entry of ``robot`` (anything with a hashable ``key``), marked most recently used."""
    return _TABLE.entry(robot.key)


def cache_info() -> CacheInfo:
    """Size, bound and lookup counts of the robot cache."""
    with _TABLE.lock:
        return CacheInfo(len(_TABLE.entries), _TABLE.bound, _TABLE.hits, _TABLE.misses)


def clear_cache() -> None:
    """Forget every robot's compiled functions."""
    with _TABLE.lock:
        _TABLE.entries.clear()


class SlotView(MutableMapping[Hashable, Any]):
    """A dict-like view ``robot.key -> object`` of one named slot over the cached robots.

    Kept so that code written against the former per-module dictionaries (``bounds._NLP_CACHE``,
    ``constraints._MARGIN_NLP_CACHE``, ``kinematics._CACHE``) still reads and replaces entries.
    """

    def __init__(self, name: str) -> None:
        self.name = name

    def _entry(self, key: Hashable) -> RobotCache | None:
        with _TABLE.lock:
            return _TABLE.entries.get(key)

    def __getitem__(self, key: Hashable) -> Any:
        rc = self._entry(key)
        value = None if rc is None else rc.peek(self.name)
        if value is None:
            raise KeyError(key)
        return value

    def __setitem__(self, key: Hashable, value: Any) -> None:
        _TABLE.entry(key).put(self.name, value)

    def __delitem__(self, key: Hashable) -> None:
        rc = self._entry(key)
        if rc is None or rc.peek(self.name) is None:
            raise KeyError(key)
        rc.drop(self.name)

    def _keys(self) -> list[Hashable]:
        with _TABLE.lock:
            entries = list(_TABLE.entries.items())
        return [k for k, rc in entries if rc.peek(self.name) is not None]

    def __iter__(self) -> Iterator[Hashable]:
        return iter(self._keys())

    def __len__(self) -> int:
        return len(self._keys())
