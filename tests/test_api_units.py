"""The Python API takes SI units; a value of an implausible magnitude (typically given in kN/mm by mistake) is
an InputError that names the argument and the unit expected."""
from __future__ import annotations

import math

import pytest

from padopt.errors import InputError
from padopt.layout.plain import plain_track


@pytest.mark.parametrize("argument, value", [
    ("ballast_modulus", 107.0),  # (kN/mm)/m instead of N/m per m
    ("rail_pad", 200.0),  # kN/mm instead of N/m
    ("plate_pad_modulus", 133.0),
    ("pitch", 600.0),  # mm instead of m
    ("ballast_modulus", math.nan),
    ("rail_pad", math.inf),
])
def test_implausible_magnitude_names_the_argument_and_the_si_unit(argument, value):
    with pytest.raises(InputError, match=rf"{argument}: .*SI") as err:
        plain_track(**{argument: value})
    assert "plain_track" in str(err.value)


def test_si_values_of_ordinary_track_are_accepted():
    lay = plain_track(ballast_modulus=107e6, rail_pad=200e6, pitch=0.6)
    assert lay.sleepers[0].ballast_modulus == 107e6
