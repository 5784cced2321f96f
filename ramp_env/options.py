"""Declared options: dataclass fields that carry their meaning, unit and valid values.

:func:`option` makes such a field; its :class:`OptionSpec` (the field's metadata) is the one source
of what the option is: :func:`check_options` validates a dataclass from it, :func:`documented`
writes it into the class docstring, and the docs' options table (:mod:`agents.doc_tables`) prints it.
:func:`forward` exposes another dataclass's option (a plant parameter, a simulator setting) with its
default and valid values, and :func:`owned` hands the forwarded values back to that dataclass.
Checks that a field alone cannot express (one field against another, a network's CFL limit) stay
with the classes.
"""

from __future__ import annotations

import inspect
import math
import re
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

#: The metadata key of a field's :class:`OptionSpec`.
SPEC = "option"


@dataclass(frozen=True)
class OptionSpec:
    """What an option is: ``doc`` (one line, Markdown), its ``unit`` ("—": none), its valid values
    (a number in [``low``, ``high``], each bound optional and open where ``low_open`` / ``high_open``,
    an ``integer`` one, or one of ``choices``; None too where ``optional``), ``allowed`` (what the
    docs add to those, Markdown: the checks that live elsewhere), and ``owner``, the dataclass the
    value goes to (None: the declaring one), ``mapping`` where the value is a dict of its fields."""

    doc: str
    unit: str = "—"
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    integer: bool = False
    optional: bool = False
    choices: Collection | None = None
    allowed: str = ""
    owner: type | None = None
    mapping: bool = False

    @property
    def bounds(self) -> tuple[float, float, bool, bool] | None:
        """(low, high, low inclusive, high inclusive) where the valid values are one closed-off interval."""
        if self.low is None or self.high is None:
            return None
        return self.low, self.high, not self.low_open, not self.high_open

    def interval(self) -> str:
        """The valid interval as text: ``[0, 1)``, ``> 0``, ``an integer in [1, 64]``."""
        low = None if self.low is None else f"{'(' if self.low_open else '['}{_number(self.low)}"
        high = None if self.high is None else f"{_number(self.high)}{')' if self.high_open else ']'}"
        text = (f"in {low}, {high}" if low and high
                else f"{'>' if self.low_open else '>='} {_number(self.low)}" if low
                else f"{'<' if self.high_open else '<='} {_number(self.high)}")
        return f"an integer {text}" if self.integer else text

    def check(self, name: str, value: Any) -> None:
        """ValueError naming ``name``, ``value`` and the valid values unless ``value`` is one."""
        if value is None and self.optional:
            return
        if self.choices is not None:
            # 1 == True in Python: a bool matches only a bool, and a bool only a bool
            if not any(value == c and isinstance(value, bool) == isinstance(c, bool) for c in self.choices):
                if all(isinstance(c, bool) for c in self.choices):
                    raise ValueError(f"{name} must be True or False, got {value!r}")
                raise ValueError(f"{name}: unknown value {value!r}; valid: {list(self.choices)}")
        elif self.low is not None or self.high is not None:
            kinds = (int, np.integer) if self.integer else (int, float, np.integer, np.floating)
            if isinstance(value, bool) or not isinstance(value, kinds) or not self._inside(value):
                unit = "" if self.unit == "—" else f" ({self.unit})"
                finite = "" if self.integer or self.bounds else "a finite number "
                raise ValueError(f"{name} must be {finite}{self.interval()}{' or None' if self.optional else ''}{unit}, "
                                 f"got {value!r}")

    def _inside(self, value: float) -> bool:
        if not math.isfinite(value):
            return False
        above = self.low is None or (value > self.low if self.low_open else value >= self.low)
        return above and (self.high is None or (value < self.high if self.high_open else value <= self.high))

    def allowed_text(self) -> str:
        """The valid values as the docs print them (Markdown)."""
        parts = []
        if self.choices is not None:
            parts.append(", ".join(str(c) if c is None or isinstance(c, bool) else f"`{c}`" for c in self.choices))
        elif self.mapping and self.owner is not None:
            names = ", ".join(f"`{f.name}`" for f in fields(self.owner))
            parts.append(f"a dict of `{self.owner.__name__}` fields ({names})")
        elif self.low is not None or self.high is not None:
            parts.append(self.interval().removeprefix("in "))
        parts += [self.allowed] if self.allowed else []
        return "; ".join(parts) + (", or None" if self.optional else "")


def _number(x: float) -> str:
    return f"{x:g}".replace("e+0", "e").replace("e+", "e")


def option(default: Any, *, doc: str, **spec: Any) -> Any:
    """A dataclass field with ``default`` and its :class:`OptionSpec` (``doc`` and ``spec``'s fields)."""
    return field(default=default, metadata={SPEC: OptionSpec(doc=doc, **spec)})


def spec_of(f: Any) -> OptionSpec | None:
    """The :class:`OptionSpec` of the dataclass field ``f`` (None: not an option)."""
    return f.metadata.get(SPEC)


def forward(owner: type, name: str, **changes: Any) -> Any:
    """A field for ``owner``'s option ``name``: its default and spec, ``changes`` replacing some of
    them (``default``, a ``doc`` in the forwarding class's terms), the value going to ``owner``."""
    f = next(f for f in fields(owner) if f.name == name)
    default = changes.pop("default", f.default)
    return field(default=default, metadata={SPEC: replace(spec_of(f), owner=owner, **changes)})


def check_options(obj: Any, prefix: str = "") -> None:
    """Check every option field of the dataclass ``obj`` against its spec (errors name ``prefix + name``)."""
    for f in fields(obj):
        spec = spec_of(f)
        if spec is not None:
            spec.check(prefix + f.name, getattr(obj, f.name))


def fields_of(cls: type, value: Mapping[str, Any] | None, name: str) -> dict[str, Any]:
    """``value``, a dict of ``cls``'s fields (None: none), as keywords for ``cls``; ValueError naming
    the option ``name`` and an unknown field."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ValueError(f"{name} must be a dict of {cls.__name__} fields, got {value!r}")
    valid = [f.name for f in fields(cls)]
    unknown = sorted(set(value) - set(valid))
    if unknown:
        raise ValueError(f"{name}: unknown field(s) {unknown}; valid: {valid}")
    return dict(value)


def owned(obj: Any, owner: type) -> dict[str, Any]:
    """The values of ``obj``'s options that go to ``owner`` (:func:`forward`; a ``mapping`` option's
    entries), as ``owner``'s keywords."""
    values: dict[str, Any] = {}
    for f in fields(obj):
        spec = spec_of(f)
        if spec is not None and spec.owner is owner:
            if spec.mapping:
                values.update(fields_of(owner, getattr(obj, f.name), f.name))
            else:
                values[f.name] = getattr(obj, f.name)
    return values


def _rst(markdown: str) -> str:
    """A Markdown line as reStructuredText: ```x``` literals doubled, links as their text."""
    return re.sub(r"\[([^\]]+)\]\([^)]+\)", r"\1", re.sub(r"`([^`]+)`", r"``\1``", markdown))


def documented(cls: type) -> type:
    """Class decorator: append each option field's default, unit, valid values and doc to the docstring."""
    lines = []
    for f in fields(cls):
        spec = spec_of(f)
        if spec is not None:
            unit = "" if spec.unit == "—" else f"{spec.unit}; "
            lines.append(f"* ``{f.name}`` = ``{f.default!r}`` ({unit}{_rst(spec.allowed_text())}): {_rst(spec.doc)}")
    heading = "Fields (default, unit and valid values, meaning):"
    cls.__doc__ = f"{inspect.cleandoc(cls.__doc__ or '')}\n\n{heading}\n\n" + "\n".join(lines) + "\n"
    return cls
