"""Declared options (:mod:`ramp_env.options`): a field's spec checks its values with one-line
errors, prints its valid values, is forwarded with its default, and hands forwarded values back."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from ramp_env.options import OptionSpec, check_options, documented, forward, option, owned


@documented
@dataclass(frozen=True)
class Owner:
    """A dataclass that uses its options."""

    share: float = option(0.5, doc="a share", unit="fraction", low=0.0, high=1.0, high_open=True)
    count: int = option(2, doc="how many", low=1, high=8, integer=True)
    rule: str = option("a", doc="the rule", choices=("a", "b"))
    cap: float | None = option(None, doc="a cap", low=0.0, low_open=True, optional=True)

    def __post_init__(self) -> None:
        check_options(self)


@dataclass(frozen=True)
class Front:
    """Options forwarded to :class:`Owner`, and a dict of its fields."""

    share: float = forward(Owner, "share", doc="the owner's share")
    on: bool = option(True, doc="on or off", choices=(True, False))
    extra: dict | None = option(None, doc="more of the owner's fields", owner=Owner, mapping=True, optional=True)


@pytest.mark.parametrize(("values", "message"), [
    ({"share": 1.0}, r"^share must be in \[0, 1\) \(fraction\), got 1.0$"),
    ({"share": float("nan")}, "share must be in"),
    ({"share": True}, "share must be in"),
    ({"count": 2.0}, r"^count must be an integer in \[1, 8\], got 2.0$"),
    ({"count": 9}, "count must be an integer in"),
    ({"rule": "c"}, r"^rule: unknown value 'c'; valid: \['a', 'b'\]$"),
    ({"cap": 0.0}, r"^cap must be a finite number > 0 or None, got 0.0$"),
])
def test_a_bad_value_is_named_with_the_valid_ones(values, message):
    with pytest.raises(ValueError, match=message):
        Owner(**values)


def test_good_values_pass_and_a_bool_is_no_number():
    Owner(share=np.float32(0.25), count=np.int64(8), cap=None)
    with pytest.raises(ValueError, match="^on must be True or False, got 1$"):
        check_options(Front(on=1))


def test_the_valid_values_as_the_docs_print_them():
    specs = {f: Owner.__dataclass_fields__[f].metadata["option"] for f in ("share", "count", "rule", "cap")}
    assert [s.allowed_text() for s in specs.values()] == ["[0, 1)", "an integer in [1, 8]", "`a`, `b`", "> 0, or None"]
    assert specs["share"].bounds == (0.0, 1.0, True, False) and specs["cap"].bounds is None
    assert OptionSpec(doc="", low=0.0, high=1e6, allowed="and more").allowed_text() == "[0, 1e6]; and more"
    assert "* ``count`` = ``2`` (an integer in [1, 8]): how many" in Owner.__doc__


def test_a_forwarded_option_keeps_its_default_and_goes_back_to_its_owner():
    front = Front(extra={"rule": "b"})
    spec = Front.__dataclass_fields__["share"].metadata["option"]
    assert front.share == 0.5 and spec.owner is Owner and spec.high_open and spec.doc == "the owner's share"
    assert owned(front, Owner) == {"share": 0.5, "rule": "b"}
    assert Owner(**owned(front, Owner)) == Owner(rule="b")
    with pytest.raises(ValueError, match=r"^extra: unknown field\(s\) \['colour'\]; valid: \['share', 'count', 'rule', 'cap'\]$"):
        owned(Front(extra={"colour": 1}), Owner)
    with pytest.raises(ValueError, match="^extra must be a dict of Owner fields, got 5$"):
        owned(Front(extra=5), Owner)
