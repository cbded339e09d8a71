"""Preset low-latency: the paper's world unchanged, and only the link and the stream mode differ."""
from __future__ import annotations

import dataclasses
import tomllib

from dualsweep.rig import load_rig, preset_text


def test_low_latency_is_the_paper_world_with_the_fast_link():
    paper, fast = load_rig(preset="paper"), load_rig(preset="low-latency")
    paper_table, fast_table = tomllib.loads(preset_text("paper")), tomllib.loads(preset_text("low-latency"))
    world = set(paper_table) - {"board", "host"}
    assert world and {k: fast_table[k] for k in world} == {k: paper_table[k] for k in world}
    assert set(fast_table) == set(paper_table)
    changed = {f.name for f in dataclasses.fields(paper.board)
               if getattr(paper.board, f.name) != getattr(fast.board, f.name)}
    assert changed == {"baud", "usb_latency_timer_ms", "stream"}
    assert (fast.board.baud, fast.board.usb_latency_timer_ms, fast.board.stream) == (921600, 1, "per_pulse")
    # the host asks for per_pulse, and models the rotor's angle error shared by a sweep's sensors
    assert dataclasses.replace(fast.host, stream=None, angle_noise_common=0.0) == paper.host
    assert fast.host.stream == "per_pulse" and fast.host.angle_noise_common == 0.95


def test_the_low_latency_baud_is_within_the_uart_tolerance():
    # UM10375: baud = PCLK / (16 (256 DLM + DLL) (1 + DIVADDVAL / MULVAL)); DLL 3, 5/8 at 72 MHz:
    # 72e6 / (16 · 3 · 13/8) = 72e6 / 78 = 923 076.9 baud, 0.160 % above 921 600 (tolerance 2 %)
    table = tomllib.loads(preset_text("low-latency"))
    assert table["board"]["baud"] == 921600
    assert abs(72e6 / 78 / 921600 - 1 - 0.0016026) < 1e-6
