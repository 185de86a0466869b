"""Typed parameter tables: converters, manifest-style errors, and the options the command line builds."""

import argparse

import pytest

from vibrotrack.pipeline.errors import InputError
from vibrotrack.pipeline.parameters import Parameter, box, flag, integer, integers, names, number, parse_parameters

#: No Taichi kernel, array or process here: these tests run once, in the cpu half (tests/conftest.py).
pytestmark = pytest.mark.arch_independent


@pytest.mark.parametrize("convert, text, value", [
    (number, "2.5", 2.5), (integer, "12", 12), (integer, "12.0", 12), (flag, "yes", True), (flag, "0", False),
    (integers, "210, 259", [210, 259]), (names, "vtm, vpf,", ["vtm", "vpf"]), (box, "1 2,3 4", [1.0, 2.0, 3.0, 4.0]),
])
def test_converters_take_text_and_their_own_values(convert, text, value):
    assert convert(text) == value
    assert convert(convert(text)) == value  # converting twice changes nothing


@pytest.mark.parametrize("convert, bad", [
    (number, "abc"), (number, "nan"), (number, True), (integer, "1.5"), (flag, "maybe"), (integers, "a,b"),
    (integers, "-1"), (box, "1,2,3"),
])
def test_converters_refuse_with_what_they_expected(convert, bad):
    with pytest.raises(ValueError, match="must be"):
        convert(bad)


def test_parse_parameters_names_where_and_the_column():
    table = {p.name: p for p in [Parameter("half_width", number), Parameter("mode", str, "a", choices=("a", "b"))]}
    assert parse_parameters(table, {"half-width": "10", "--mode": "b", "absent": None}) == {"half_width": 10.0,
                                                                                             "mode": "b"}
    with pytest.raises(InputError, match=r"^m.csv, line 3: column 'half-width' must be a number; got 'x'$"):
        parse_parameters(table, {"half-width": "x"}, where="m.csv, line 3")
    with pytest.raises(InputError, match="column 'mode' must be one of a, b; got 'c'"):
        parse_parameters(table, {"mode": "c"})
    with pytest.raises(InputError, match="column 'speed' is not a parameter here .*half_width, mode"):
        parse_parameters(table, {"speed": 1})


def test_command_line_options_come_from_the_table():
    from vibrotrack.pipeline.cli import add_parameters, parameter_values

    table = {p.name: p for p in [Parameter("f0", number, None, "Hz", required=True), Parameter("gate", flag, True),
                                 Parameter("progress", flag, None), Parameter("maps", integers)]}
    parser = argparse.ArgumentParser()
    add_parameters(parser, table)
    args = parser.parse_args(["--f0", "110", "--no-gate", "--no-progress", "--maps", "3,4"])
    assert parameter_values(args, table) == {"f0": 110.0, "gate": False, "progress": False, "maps": [3, 4]}
    assert parameter_values(parser.parse_args(["--f0", "1"]), table) == {"f0": 1.0, "gate": True}
    with pytest.raises(InputError, match=r"^--f0 must be a number; got 'x'$"):
        parameter_values(parser.parse_args(["--f0", "x"]), table)
    optional = argparse.ArgumentParser()
    add_parameters(optional, table, optional=True)  # a batch's options: nothing required, nothing set unless given
    assert vars(optional.parse_args([])) == {}
