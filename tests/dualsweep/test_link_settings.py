"""The link settings of docs/host-io.md: the LPC1313's baud rates at 72 MHz, by UM10375's formula."""
from __future__ import annotations

import re
from fractions import Fraction
from pathlib import Path

from firmware_model.uart import divider_for

DOC = Path(__file__).resolve().parents[2] / "docs" / "host-io.md"


def _um10375(pclk, dlm, dll, divaddval, mulval):
    """UM10375, UART: PCLK / (16 × (256 DLM + DLL) × (1 + DIVADDVAL / MULVAL))."""
    return Fraction(pclk, 16 * (256 * dlm + dll)) / (1 + Fraction(divaddval, mulval))


def test_two_rates_by_hand():
    # 115200: DL = 26, 1 + 1/2: 72e6 / (16 · 26 · 1.5) = 72e6 / 624 = 115 384.6, +0.160 %
    d = divider_for(72_000_000, 115200)
    assert (d.dl, d.divaddval, d.mulval) == (26, 1, 2)
    assert _um10375(72_000_000, 0, 26, 1, 2) == Fraction(72_000_000, 624) == d.actual_baud
    # 921600: DL = 3 (the floor with the fractional divider on), 1 + 5/8: 72e6 / 78 = 923 076.9
    d = divider_for(72_000_000, 921600)
    assert (d.dl, d.divaddval, d.mulval) == (3, 5, 8)
    assert _um10375(72_000_000, 0, 3, 5, 8) == Fraction(72_000_000, 78) == d.actual_baud
    assert abs(d.error - (72e6 / 78 / 921600 - 1)) < 1e-12 and abs(d.error) < 0.002


def test_the_documented_table_is_what_the_firmware_sets():
    rows = re.findall(r"^\| (\d+) \| (\d+) \| (\d+) \| (\d+) \| (\d+) \| ([\d.]+) \| ([+-][\d.]+) % \|",
                      DOC.read_text(), re.M)
    assert [int(r[0]) for r in rows] == [9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600]
    for baud, dlm, dll, divaddval, mulval, actual, error in rows:
        d = divider_for(72_000_000, int(baud))
        assert (d.dl, d.divaddval, d.mulval) == (256 * int(dlm) + int(dll), int(divaddval), int(mulval))
        rate = _um10375(72_000_000, int(dlm), int(dll), int(divaddval), int(mulval))
        assert abs(float(rate) - float(actual)) < 0.05 and abs(float(rate / int(baud) - 1) * 100 - float(error)) < 0.005
        assert abs(d.error) <= 0.02     # within the UART's tolerance, as divider_for promises
