"""One numba object over a tuple of arrays, so that a compiled call unboxes one argument.

Calling a compiled function unboxes each array argument (~0.15 us each): a plant kernel takes
~60 arrays, ~10 us a call, as much as the physics of one scenario-cycle. A :class:`Bundle` is a
numba StructRef holding the tuple (the arrays themselves, shared, not copied); the kernel
unpacks ``b.items`` at no cost. Build it once over arrays that are only ever updated in place.

The bundle's constructor is compiled once per tuple type into numba's on-disk cache, whose index
names the types' modules; a tuple holding a named tuple from outside the package (a plant defined
elsewhere, a test's toy plant) is compiled in the process only, so that the cache never names a
module another process may not import. numba unpickles that index before it checks that the
index is fresh, so an index naming a type that a later version removed cannot be loaded (an
``AttributeError`` or ``ImportError``): the index is then emptied and the constructor compiled
into it anew (in the process only, where the index cannot be written).
"""

from __future__ import annotations

from numba import njit, types
from numba.core.extending import overload
from numba.experimental import structref


@structref.register
class BundleType(types.StructRef):
    """numba's type of a :class:`Bundle` (one type per tuple type)."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class Bundle(structref.StructRefProxy):
    """A tuple ``items`` of arrays and numbers behind one numba object (see the module docstring).

    Pickles (and deep-copies) as its tuple, so that an owner pickled with it gets a bundle over
    its own unpickled arrays.
    """

    def __reduce__(self):
        return bundle, (self.items,)


structref.define_boxing(BundleType, Bundle)


def _new(items):  # pragma: no cover - replaced by numba
    raise NotImplementedError("compiled only")


@overload(_new)
def _new_impl(items):  # pragma: no cover - compiled by numba
    typ = BundleType([("items", items)])

    def impl(items):
        b = structref.new(typ)
        b.items = items
        return b
    return impl


def _make(items):  # pragma: no cover - compiled by numba
    return _new(items)


_cached, _in_process = njit(cache=True)(_make), njit(_make)


def _package_types(items) -> bool:
    """True if every named tuple in ``items`` (nested) is one of this package's."""
    if isinstance(items, tuple):
        own = type(items) is tuple or type(items).__module__.split(".")[0] == __name__.split(".")[0]
        return own and all(_package_types(x) for x in items)
    return True


def _refilled(items):
    """The bundle compiled into an emptied on-disk index (numba's ``Cache.flush``), so that a stale
    index (one naming a module a later version moved) costs one compile, not one per process; in
    the process only where the index cannot be emptied."""
    try:
        _cached._cache.flush()
        return _cached(items)
    except (AttributeError, ImportError, OSError):
        return _in_process(items)


def bundle(items: tuple) -> Bundle:
    """A :class:`Bundle` over ``items`` (compiled once per tuple type; cached on disk for the package's types)."""
    if _package_types(items):
        try:
            b = _cached(items)
        except (AttributeError, ImportError):  # a stale on-disk index (module docstring): emptied once, then refilled
            b = _refilled(items)
    else:
        b = _in_process(items)
    b.items = items
    return b
