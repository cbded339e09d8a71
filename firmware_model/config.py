"""The `[board]` table of a rig: the LPC1313 board's clock, timing costs, UART, USB bridge and firmware options.

Every key is validated here; an error names the key, the bad value and what is allowed.
docs/firmware.md explains each parameter and where its default comes from.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

from protocol.config_reader import Reader, read_table

from .uart import UartDivider, divider_for

STREAM_MODES = ("off", "per_sweep", "per_revolution", "per_pulse")

# key: (type, low, high): the allowed closed range of each numeric key
_RANGES: dict[str, tuple[type, float, float]] = {
    "pclk_hz": (int, 1_000_000, 72_000_000),
    "prescaler": (int, 0, 65_535),
    "crystal_ppm": (float, 0.0, 500.0),
    "drift_ppm": (float, 0.0, 100.0),
    "drift_period_s": (float, 1.0, 1e7),
    "flash_wait_states": (int, 0, 3),
    "sync_delay_cycles": (int, 0, 16),
    "irq_jitter_cycles": (int, 0, 12),
    "gpio_sync_cycles": (int, 0, 16),
    "capture_read_cycles": (int, 1, 1000),
    "capture_handler_cycles": (int, 2, 100_000),
    "match_handler_cycles": (int, 1, 100_000),
    "gpio_read_cycles": (int, 1, 1000),
    "gpio_handler_cycles": (int, 2, 100_000),
    "uart_handler_cycles": (int, 1, 100_000),
    "main_edge_cycles": (int, 1, 1_000_000),
    "main_frame_cycles": (int, 1, 10_000_000),
    "main_byte_cycles": (int, 0, 100_000),
    "timer_irq_priority": (int, 0, 7),
    "gpio_irq_priority": (int, 0, 7),
    "uart_irq_priority": (int, 0, 7),
    "boot_cycles": (int, 0, 720_000_000),
    "timer_start_gap_cycles": (int, 0, 1000),
    "edge_buffer_entries": (int, 4, 4096),
    "tx_buffer_bytes": (int, 128, 65_536),
    "baud": (int, 1200, 3_000_000),
    "usb_latency_timer_ms": (int, 1, 255),
    "usb_packet_bytes": (int, 8, 512),
    "usb_out_latency_us": (int, 0, 100_000),
    "status_interval_ms": (int, 0, 65_535),
    "lock_syncs": (int, 1, 16),
    "unlock_misses": (int, 1, 16),
    "sync_tolerance_us": (int, 1, 10_000),
}


def _firmware(r: Reader, value) -> str:
    """The firmware key: 'model', 'arm' or the path of an existing ELF file."""
    allowed = "must be 'model' (the Python firmware), 'arm' (the firmware/ image) or the path of an ELF image"
    if not isinstance(value, str) or not value:
        raise r.fail("firmware", value, allowed)
    if value in ("model", "arm"):
        return value
    path = Path(value)
    if not path.is_file():
        raise r.fail("firmware", value, f"no such file; {allowed}")
    if path.read_bytes()[:4] != b"\x7fELF":
        raise r.fail("firmware", value, f"not an ELF file; {allowed}")
    return value


@dataclass(frozen=True)
class BoardConfig:
    """One tracked object's board: LPC1313 clock and timing, UART and USB bridge, firmware options."""

    pclk_hz: int = 72_000_000          # nominal crystal x PLL; the timers' and UART's PCLK
    prescaler: int = 0                 # PR of every timer: ticks run at PCLK / (PR + 1)
    crystal_ppm: float = 20.0          # tolerance: each board draws its error uniformly in +-crystal_ppm
    drift_ppm: float = 1.0             # amplitude of the slow (thermal) drift on top of it
    drift_period_s: float = 600.0      # period of that drift
    flash_wait_states: int = 3         # FLASHCFG at 72 MHz; adds to interrupt entry (vector fetch)
    sync_delay_cycles: int = 2         # capture input synchroniser before CR0 latches TC
    irq_jitter_cycles: int = 3         # the current instruction finishing: 0..N extra entry cycles
    gpio_sync_cycles: int = 2          # GPIO edge detector synchroniser
    capture_read_cycles: int = 8       # handler cycles before it reads IR, CR0 and the pin
    capture_handler_cycles: int = 185  # timer handler body, one capture (measured on the ARM image: 186-187)
    match_handler_cycles: int = 90     # body cycles for a match alone (wrap, window, status tick; ARM image: ~90)
    gpio_read_cycles: int = 10         # GPIO handler cycles before it reads MIS, the pins and CT32B0's TC
    gpio_handler_cycles: int = 318     # GPIO handler body (measured on the ARM image, one or two pins: 318)
    uart_handler_cycles: int = 420     # UART handler body: refill up to 16 bytes / drain RX (ARM image: 414-447)
    main_edge_cycles: int = 150        # main loop: one edge from the ring into pulse/sync state
    main_frame_cycles: int = 600       # main loop: build one frame (fixed part)
    main_byte_cycles: int = 40         # main loop: CRC-32 + COBS + copy, per frame byte
    timer_irq_priority: int = 1        # NVIC priorities, 0 = highest (LPC13xx has 3 bits)
    gpio_irq_priority: int = 1
    uart_irq_priority: int = 3
    boot_cycles: int = 72_000          # reset to timers started
    timer_start_gap_cycles: int = 4    # the timers start one TCR write after another
    edge_buffer_entries: int = 64      # ring from the capture handlers to the main loop
    tx_buffer_bytes: int = 1024        # software TX ring in front of the 16-byte UART FIFO
    baud: int = 115_200                # requested; the fractional divider gives the actual rate
    usb_latency_timer_ms: int = 16     # USB-serial bridge (FTDI) latency timer
    usb_packet_bytes: int = 64         # USB bulk packet, 2 of which are the bridge's status bytes
    usb_out_latency_us: int = 1000     # host write to the bridge's UART TX (one USB frame)
    stream: str = "per_sweep"          # Sweep streaming at power-on: off, per_sweep, per_revolution, per_pulse
    status_interval_ms: int = 1000     # Status period at power-on, 0 = off
    lock_syncs: int = 3                # consecutive consistent syncs to lock
    unlock_misses: int = 3             # consecutive missing syncs to unlock
    sync_tolerance_us: int = 200       # how far from its predicted time a sync may land when locked
    forward_broadcast: bool = True     # send the base station's broadcast as BaseStationInfo (protocol v1.1)
    firmware_version: str = "1.0.0"
    firmware: str = "model"            # "model" (firmware.py), "arm" (firmware/'s image) or an ELF path

    @classmethod
    def from_table(cls, table: dict) -> BoardConfig:
        """Validate the rig's [board] table (empty = defaults); raises ConfigError naming the bad key."""
        return read_table(table, "board", cls.read)

    @classmethod
    def read(cls, r: Reader) -> BoardConfig:
        """Take every key of the [board] table out of ``r``; the caller rejects what is left."""
        values = {}
        for f in fields(cls):
            if isinstance(f.default, bool):
                values[f.name] = r.boolean(f.name, f.default)
            elif f.name == "stream":
                values[f.name] = r.choice(f.name, f.default, STREAM_MODES)
            elif f.name == "firmware_version":
                value = r.raw(f.name, f.default)
                parts = value.split(".") if isinstance(value, str) else []
                if len(parts) != 3 or not all(p.isdigit() and int(p) < 256 for p in parts):
                    raise r.fail(f.name, value, "must be 'MAJOR.MINOR.PATCH', each 0..255")
                values[f.name] = value
            elif f.name == "firmware":
                values[f.name] = _firmware(r, r.raw(f.name, f.default))
            else:
                kind, low, high = _RANGES[f.name]
                values[f.name] = (r.integer(f.name, f.default, low, high) if kind is int
                                  else r.number(f.name, f.default, low, high))
        config = cls(**values)
        config.uart_divider()  # raises when the baud cannot be made from this PCLK
        return config

    @property
    def tick_hz(self) -> float:
        """Nominal timer tick rate in Hz."""
        return self.pclk_hz / (self.prescaler + 1)

    def firmware_version_tuple(self) -> tuple[int, int, int]:
        """firmware_version as (major, minor, patch)."""
        return tuple(int(p) for p in self.firmware_version.split("."))

    def uart_divider(self) -> UartDivider:
        """The UART divider the firmware programs for this baud."""
        return divider_for(self.pclk_hz, self.baud)

