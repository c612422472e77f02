"""The one ``NAME=VALUE`` parser of the option values (``files.values``): the order kept, every
refusal one line naming the option and the item (a long item cut), a bug in a callback not taken
for a refusal; and the one integer pattern."""
from __future__ import annotations

import pytest

from ballscrew_cosim.cosim.files.values import INTEGER, SHOWN, parse_pairs, shown, split_pair


def _number(name: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{text!r} is not a number") from None


def test_pairs_in_order_each_refusal_one_line():
    assert parse_pairs(["b=2", "a=1e-3", "c==x=y"], "--opt", "expected NAME=VALUE", lambda n, t: t) == \
        {"b": "2", "a": "1e-3", "c": "=x=y"}  # the value is everything after the first '='
    assert list(parse_pairs(["b=2", "a=1"], "--opt", "expected", _number)) == ["b", "a"]
    for items, message in (
        (["a"], "--opt 'a': expected NAME=VALUE"),
        (["=1"], "--opt '=1': expected NAME=VALUE"),
        (["a=x"], "--opt 'a=x': 'x' is not a number"),
        (["a=1", "a=2"], "--opt 'a=2': a is given twice"),
        (["A=1"], "--opt 'A=1': no name 'A'"),
    ):
        def key(name: str) -> str:
            if name.isupper():
                raise ValueError(f"no name {name!r}")
            return name.lower()

        with pytest.raises(ValueError) as info:
            parse_pairs(items, "--opt", "expected NAME=VALUE", _number, key)
        assert str(info.value) == message


def test_names_resolved_before_the_twice_check():
    with pytest.raises(ValueError, match=r"^--set 'Kc=2': controller.Kc is set twice$"):
        parse_pairs(["controller.Kc=1", "Kc=2"], "--set", "expected", _number,
                    lambda n: n if "." in n else f"controller.{n}", "{name} is set twice")


def test_a_long_item_is_cut_in_the_message():
    item = "a=" + "9" * 60_000 + "x"
    with pytest.raises(ValueError) as info:
        parse_pairs([item], "--opt", "expected", lambda n, t: _number(n, shown(t)))
    line = str(info.value)
    assert "\n" not in line and len(line) < 3 * SHOWN + 100, len(line)
    assert line.startswith("--opt 'a=999") and "(60003 characters)" in line
    assert shown("short") == "'short'"
    with pytest.raises(ValueError, match=r"^--vary 'Kr': expected NAME=LOW:HIGH$"):
        split_pair("Kr", "--vary", "expected NAME=LOW:HIGH")


def test_a_bug_in_a_callback_is_not_a_refusal():
    def broken(name: str, text: str) -> float:
        raise KeyError("internal bug")

    with pytest.raises(KeyError, match="internal bug"):
        parse_pairs(["a=1"], "--opt", "expected", broken)


@pytest.mark.parametrize("text,integer", [("0", True), ("-12", True), ("+7", True), ("1.0", False), ("1e3", False),
                                          ("", False), ("12a", False), (" 1", False)])
def test_integer_pattern(text, integer):
    assert bool(INTEGER.fullmatch(text)) is integer
