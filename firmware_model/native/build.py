"""The cffi builder (API mode, out of line) of firmware_model.native._board: the board engine (engine.c)
and the firmware core (firmware/core/*.c) in one extension.

setup.py lists it as "firmware_model/native/build.py:ffibuilder", so `pip install` compiles it (a source
checkout: `python setup.py build_ext --inplace`); a failed build only warns and the pure-Python chip and
firmware run. The core's buffers get the test harness's
sizes (tests/helpers/native_core.py LIMITS), big enough for every BoardConfig, so no configuration needs
the Python fallback. Integer code only: no floating-point flags matter.
"""
from __future__ import annotations

from pathlib import Path

from cffi import FFI

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
CORE = ROOT / "firmware" / "core"
# every BoardConfig fits: edge_buffer_entries <= 4096, tx_buffer_bytes <= 65536, a pass over a full ring
LIMITS = {"EDGE_RING_MAX": 4096, "TX_RING_MAX": 65536, "PASS_FRAMES_MAX": 16384, "PASS_BYTES_MAX": 4 << 20}

CDEF = """
struct engine_config {
    int64_t prescaler, flash_wait_states, sync_delay_cycles, irq_jitter_cycles, gpio_sync_cycles,
        capture_read_cycles, capture_handler_cycles, match_handler_cycles, gpio_read_cycles, gpio_handler_cycles,
        uart_handler_cycles, main_edge_cycles, main_frame_cycles, main_byte_cycles, timer_irq_priority,
        gpio_irq_priority, uart_irq_priority, boot_cycles, timer_start_gap_cycles, sensor_count, uart_scale,
        uart_byte_sub, usb_latency_timer_ms, usb_packet_bytes;
};
struct engine_output {
    size_t packets;
    int64_t *packet;
    size_t nbytes;
    uint8_t *packet_bytes;
    size_t dones;
    int64_t *done;
};
#define ES_WORDS ...
struct engine;
struct engine *engine_new(const struct engine_config *config, const uint8_t *params_block, uint64_t jitter_seed,
                          int trace);
void engine_free(struct engine *e);
int engine_add_segments(struct engine *e, size_t n, const int64_t *counts);
size_t engine_segments(const struct engine *e);
int engine_advance(struct engine *e, size_t n, const int64_t *time_ps, const int32_t *code, int64_t until_ps);
int engine_rx_byte(struct engine *e, int64_t cycle, unsigned value);
const struct engine_output *engine_output(const struct engine *e);
void engine_state(const struct engine *e, int64_t *out);
void engine_set_index(struct engine *e, uint32_t index);
"""


ffibuilder = FFI()
ffibuilder.cdef(CDEF)
ffibuilder.set_source(
    "firmware_model.native._board",
    '#include "engine.h"',
    # relative to the project root, where setuptools builds (it refuses absolute paths)
    sources=[str(p.relative_to(ROOT)) for p in [HERE / "engine.c", *sorted(CORE.glob("*.c"))]],
    include_dirs=[str(HERE.relative_to(ROOT)), str(CORE.relative_to(ROOT))],
    define_macros=[(k, f"{v}u") for k, v in LIMITS.items()],
    extra_compile_args=["-std=c11", "-O2"],
)
