"""Real-time factor of world + firmware model + UART/USB, for the Python and the native board engine, and
the board's CPU load.

    python benchmarks/firmware.py

For 1, 10 and 100 moving objects (4-sensor "quad" constellation, paper preset, 15 Hz) it runs the
emulated world alone (the baseline), the world feeding one Python Board per object (native=False) and
the world feeding one native Board per object (the C engine, when built), interleaved, in 10 ms steps
as `dualsweep emulate` does. Figures are medians of several runs of process CPU time (the machine is
shared; wall time under contention says little); "board ms/s" is the boards' CPU per emulated second
and object (world+boards minus world alone). The CPU load is the share of the LPC1313's cycles spent in
interrupt handlers (entry and exit included), and per revolution; both engines give the same.
`rows()` is for benchmarks/run.py.
"""
from __future__ import annotations

import statistics
import sys
import time
import tomllib
from importlib import resources
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from emulator import World, WorldConfig  # noqa: E402
from firmware_model import Board, BoardConfig  # noqa: E402
from firmware_model.native.board_engine import available  # noqa: E402

STEP_PS = 10**10  # 10 ms


def _world_config(objects: int) -> tuple[WorldConfig, BoardConfig]:
    table = tomllib.loads((resources.files("emulator") / "presets" / "paper.toml").read_text())
    board = tomllib.loads((resources.files("firmware_model") / "presets" / "paper.toml").read_text())["board"]
    table["objects"] = []
    for i in range(objects):
        x = -1.0 + 2.0 * (i % 10) / 9 if objects > 1 else 0.0
        z = -0.5 + (i // 10) * 0.1 if objects > 1 else 0.0
        table["objects"].append({"constellation": "quad", "trajectory": {
            "type": "lissajous", "center_m": [x, 2.0, z], "amplitude_m": [0.1, 0.1, 0.05],
            "frequency_hz": [0.2, 0.13, 0.3]}})
    return WorldConfig.from_table(table), BoardConfig.from_table(board)


def _run(world_config: WorldConfig, board_config: BoardConfig, duration_s: float, boards_on: bool,
         native: bool = False):
    """CPU seconds to emulate duration_s; edges; handler cycles; PCLK cycles; host bytes (summed over
    boards); the boards (the native engine's if ``native``)."""
    start = time.process_time()
    world = World(world_config, 1)
    boards = [Board(board_config, sensor_count=o.constellation.size, device_id=i, seed=1,
                    nominal_rotor_hz=world_config.rotor_rate_hz, native=native) for i, o in enumerate(world.objects)]
    edges = received = 0
    for k in range(1, round(duration_s * 1e12 / STEP_PS) + 1):
        until = k * STEP_PS
        batch = world.advance(until)
        world.take_crossings()
        edges += len(batch)
        if boards_on:
            per = [[] for _ in boards]
            for e in batch:
                per[e.object_id].append(e)
            for b, mine in zip(boards, per):
                for _, data in b.advance(until, mine):
                    received += len(data)
    cpu = time.process_time() - start
    handler = sum(b.handler_cycles for b in boards) if boards_on else 0
    cycles = sum(b.crystal.cycle_at(round(duration_s * 1e12)) for b in boards)
    return cpu, edges, handler, cycles, received, boards


CASES = [(1, 20.0), (10, 4.0), (100, 1.0)]  # (objects, emulated seconds)


def rows(repeats: int = 3) -> list[dict]:
    """One row per object count: RTF of world alone, world + Python boards and world + native boards
    (medians of interleaved runs), the boards' CPU per emulated object-second, CPU load."""
    out = []
    native = available()
    for n, duration in CASES:
        wc, bc = _world_config(n)
        alone, python, fast = [], [], []
        for _ in range(repeats):  # interleaved, so a busy spell on the machine hits all alike
            alone.append(_run(wc, bc, duration, False)[0])
            cpu, edges, handler, cycles, received, _ = _run(wc, bc, duration, True)
            python.append(cpu)
            if native:
                result = _run(wc, bc, duration, True, native=True)
                if result[2:5] != (handler, cycles, received):
                    raise RuntimeError(f"{n} objects: the native boards' handler cycles or host bytes differ")
                fast.append(result[0])
        world_cpu, python_cpu = statistics.median(alone), statistics.median(python)
        revolutions = duration * wc.rotor_rate_hz * n
        row = {
            "benchmark": "firmware", "objects": n, "sensors": 4 * n, "emulated_s": duration,
            "edges_per_emulated_s": round(edges / duration),
            "world_rtf": round(duration / world_cpu, 1),
            "world_firmware_uart_rtf": round(duration / python_cpu, 1),
            "firmware_only_rtf": round(duration / max(python_cpu - world_cpu, 1e-9), 1),
            "firmware_us_per_edge": round((python_cpu - world_cpu) / edges * 1e6, 2),
            "board_ms_per_object_s": round((python_cpu - world_cpu) / duration / n * 1e3, 3),
            "host_bytes_per_s": round(received / duration),
            "handler_cycles_per_rev": round(handler / revolutions),
            "cpu_load_pct": round(100 * handler / cycles, 3),
        }
        if native:
            native_cpu = statistics.median(fast)
            row.update({
                "native_world_firmware_uart_rtf": round(duration / native_cpu, 1),
                "native_firmware_us_per_edge": round((native_cpu - world_cpu) / edges * 1e6, 2),
                "native_board_ms_per_object_s": round((native_cpu - world_cpu) / duration / n * 1e3, 3),
                # None: the board's share is below the world's run-to-run noise (the subtraction went negative)
                "native_speedup": (round((python_cpu - world_cpu) / (native_cpu - world_cpu), 1)
                                   if native_cpu > world_cpu else None),
            })
        out.append(row)
    return out


def main() -> None:
    table = rows()
    print(f"{'objects':>7} {'edges/s':>8} {'world RTF':>10} {'world+py RTF':>13} {'world+C RTF':>12} "
          f"{'py board ms/s':>14} {'C board ms/s':>13} {'C speedup':>10} {'host B/s':>9} {'handler cyc/rev':>16} "
          f"{'CPU load %':>11}")
    for r in table:
        if "native_speedup" in r:
            c_rtf = f"{r['native_world_firmware_uart_rtf']:12.1f}"
            c_ms = f"{r['native_board_ms_per_object_s']:13.3f}" if r["native_speedup"] else f"{'< noise':>13}"
            c_x = f"{r['native_speedup']:9.1f}x" if r["native_speedup"] else f"{'-':>10}"
        else:
            c_rtf, c_ms, c_x = f"{'-':>12}", f"{'-':>13}", f"{'-':>10}"
        print(f"{r['objects']:7d} {r['edges_per_emulated_s']:8d} {r['world_rtf']:10.1f} "
              f"{r['world_firmware_uart_rtf']:13.1f} {c_rtf} {r['board_ms_per_object_s']:14.3f} {c_ms} {c_x} "
              f"{r['host_bytes_per_s']:9d} {r['handler_cycles_per_rev']:16d} {r['cpu_load_pct']:11.3f}")
    print("RTF: emulated seconds per CPU second, median of 3 interleaved runs; board ms/s: (world+boards - world) "
          "CPU per emulated second and object; py = Board(native=False), C = the native engine"
          + ("" if available() else " (not built: python setup.py build_ext --inplace)")
          + ". Goal: world+fw >= 200x for 1 object.")


if __name__ == "__main__":
    main()
