"""The one number formatter: the report's tables, the sweep page and the sweep CSV."""

import functools
import math

import numpy as np
import pytest

from hexfem.report.numbers import format_number

#: How its three callers call it: pipeline.reporting (its fmt), the sweep page's ``num``
#: filter and the sweep CSV (pipeline/sweep/outputs.py).
REPORT = format_number
PAGE = functools.partial(format_number, none="–", false="")
CSV = functools.partial(format_number, digits=None, none="", true="true", false="false", sep=" ")

CASES = [
    # value, report, page, csv
    (0, "0", "0", "0"),
    (7, "7", "7", "7"),
    (1234, "1,234", "1,234", "1234"),
    (-1234567, "-1,234,567", "-1,234,567", "-1234567"),
    (10**12, "1,000,000,000,000", "1,000,000,000,000", "1000000000000"),
    (0.0, "0", "0", "0.0"),
    (-0.0, "-0", "-0", "-0.0"),
    (1.0, "1", "1", "1.0"),
    (2.5, "2.5", "2.5", "2.5"),
    (-2 / 3, "-0.6667", "-0.6667", "-0.6666666666666666"),
    (0.1 + 0.2, "0.3", "0.3", "0.30000000000000004"),
    (1234.56, "1235", "1235", "1234.56"),
    (12345.6, "1.235e+04", "1.235e+04", "12345.6"),
    (1234567890000.0, "1.235e+12", "1.235e+12", "1234567890000.0"),
    (1e16, "1e+16", "1e+16", "1e+16"),
    (0.000123456, "0.0001235", "0.0001235", "0.000123456"),
    (0.0000123456, "1.235e-05", "1.235e-05", "1.23456e-05"),
    (1e-300, "1e-300", "1e-300", "1e-300"),
    (math.nan, "nan", "nan", "nan"),
    (math.inf, "inf", "inf", "inf"),
    (-math.inf, "-inf", "-inf", "-inf"),
    (None, "None", "–", ""),
    (True, "yes", "yes", "true"),
    (False, "no", "", "false"),
    ("abc", "abc", "abc", "abc"),
    ("x<y>&z", "x<y>&z", "x<y>&z", "x<y>&z"),  # escaping is the HTML template's
    ("", "", "", ""),
    ([300, 200], "300, 200", "300, 200", "300 200"),
    ([1, 2.5, "a"], "1, 2.5, a", "1, 2.5, a", "1 2.5 a"),
    ([], "", "", ""),
]


@pytest.mark.parametrize(("value", "report", "page", "csv"), CASES)
def test_the_three_styles(value, report, page, csv):
    assert REPORT(value) == report
    assert PAGE(value) == page
    assert CSV(value) == csv


@pytest.mark.parametrize(("value", "report", "csv"), [
    (np.float64(0.1), "0.1", "0.1"),  # the CSV writes the float, not "np.float64(0.1)"
    (np.float64(12345.6), "1.235e+04", "12345.6"),
    (np.float32(1.5), "1.5", "1.5"),
    (np.int64(-1234567), "-1,234,567", "-1234567"),
    (np.int32(7), "7", "7"),
    (np.bool_(True), "yes", "true"),
    (np.bool_(False), "no", "false"),
])
def test_numpy_scalars_as_python_ones(value, report, csv):
    assert REPORT(value) == report
    assert CSV(value) == csv


def test_digits():
    assert format_number(2 / 3, 2) == "0.67"
    assert format_number(123456.0, 8) == "123456"
    assert format_number(1234, 2) == "1,234"  # integers keep every digit
    assert format_number(True, 2) == "yes"


def test_the_report_uses_it():
    from pipeline import reporting

    assert reporting.fmt is format_number
