/* The board engine: firmware_model/chip.py and peripherals.py (the LPC1313's timers, GPIO edge
 * interrupts, UART and the Cortex-M3 NVIC as an event model in exact integer PCLK cycles) in C, running
 * the firmware core (firmware/core) directly, with the model cycle costs firmware_model/firmware.py
 * charges, and what Board.advance does around the chip (board.py, crystal.py, bridge.py): the crystal's
 * ps <-> cycle maps, the UART line's byte times, the USB bridge and the frame trace. One engine_advance
 * per Board.advance: comparator edges in as an array, USB packets and delivered frames out in buffers
 * the Python wrapper (board_engine.py) reads in place.
 *
 * Contract: for the same BoardConfig, parameters block, jitter seed and inputs, every event, handler
 * cycle, USB packet and trace record is the one the Python Board (Chip + Firmware + UsbBridge) produces.
 * Times are int64 PCLK cycles (TxLine sub-cycles for the UART: cycles x MULVAL) and int64 ps, so the
 * wrapper refuses times from 2^62 ps (53 days) on.
 * Not re-entrant per engine; distinct engines may run in distinct threads (the HAL's engine is
 * thread-local).
 */
#ifndef DUALSWEEP_BOARD_ENGINE_H
#define DUALSWEEP_BOARD_ENGINE_H

#include <stddef.h>
#include <stdint.h>

/* BoardConfig's integers the chip and the model's cycle costs need (firmware_model/config.py). */
struct engine_config {
    int64_t prescaler;
    int64_t flash_wait_states;
    int64_t sync_delay_cycles;
    int64_t irq_jitter_cycles;
    int64_t gpio_sync_cycles;
    int64_t capture_read_cycles;
    int64_t capture_handler_cycles;
    int64_t match_handler_cycles;
    int64_t gpio_read_cycles;
    int64_t gpio_handler_cycles;
    int64_t uart_handler_cycles;
    int64_t main_edge_cycles;
    int64_t main_frame_cycles;
    int64_t main_byte_cycles;
    int64_t timer_irq_priority;
    int64_t gpio_irq_priority;
    int64_t uart_irq_priority;
    int64_t boot_cycles;
    int64_t timer_start_gap_cycles;
    int64_t sensor_count;
    int64_t uart_scale;             /* TxLine.scale: MULVAL */
    int64_t uart_byte_sub;          /* TxLine.byte_sub: one 8N1 character in sub-cycles */
    int64_t usb_latency_timer_ms;   /* the bridge (bridge.py) */
    int64_t usb_packet_bytes;       /* at most 512 */
};

/* What the last engine_advance produced (it clears it first); the wrapper reads it in place. */
struct engine_output {
    size_t packets;                 /* USB packets that reached the host: (arrival ps, byte count) each */
    int64_t *packet;
    size_t nbytes;                  /* their bytes, back to back */
    uint8_t *packet_bytes;
    size_t dones;                   /* frames whose last byte reached the host (trace on): seq, type, window
                                       end tick or -1 (Board.tick_to_ps makes it FrameTrace.window_close_ps),
                                       queued ps, first byte start ps, last byte end ps, delivered ps, 0 */
    int64_t *done;
};

/* Counters and lock state for the wrapper's firmware view: the index of each in engine_state's out. */
enum engine_state_word {
    ES_EDGES, ES_OVERWRITTEN, ES_SYNCS_OK, ES_SYNCS_REJECTED, ES_UART_OVERRUNS, ES_MASTER_HIGH, ES_LOCKED,
    ES_MISSES, ES_INDEX, ES_STREAM, ES_SEQ, ES_RING_COUNT, ES_CMD_QUEUED, ES_TX_LEN, ES_TX_RUNNING, ES_PERIOD0,
    ES_STATIONS,                    /* 4 x (locked, misses, index, period[0], cycle) */
    ES_INDEX_AXIS = ES_STATIONS + 20, ES_AXIS1_PERIOD, ES_DROPPED, ES_HANDLER_CYCLES, ES_START0, ES_PR1, ES_NOW,
    ES_BOOTED, ES_CR0, ES_RX_FIFO_LEN = ES_CR0 + 4, ES_RX_FIFO, ES_LSR_OE = ES_RX_FIFO + 16, ES_STATUS_TICKS,
    ES_TX_QUEUED, ES_WORDS
};

struct engine;

/* A board at reset: config, the 128-byte parameters block (firmware_params.py), the NVIC jitter seed,
 * whether to record the frame trace. NULL when out of memory. */
struct engine *engine_new(const struct engine_config *config, const uint8_t *params_block, uint64_t jitter_seed,
                          int trace);
void engine_free(struct engine *e);
/* The crystal's next n one-second segments: PCLK cycles in each (Crystal.segment_hz, from the Python Crystal
 * so the integers are its own). Every time an advance touches must lie in a segment given. 0 or -1. */
int engine_add_segments(struct engine *e, size_t n, const int64_t *counts);
size_t engine_segments(const struct engine *e);
/* Board.advance: clear the output, n comparator edges (emulated ps, sensor * 2 + level), time-ordered, then run
 * the chip to until_ps and pass its UART bytes through the line, the bridge and the frame trace. 0; -1
 * out of memory, -2 a time beyond the crystal segments given (the engine is then unusable). */
int engine_advance(struct engine *e, size_t n, const int64_t *time_ps, const int32_t *code, int64_t until_ps);
/* A byte from the host completes its stop bit at cycle. 0 or -1 (out of memory). */
int engine_rx_byte(struct engine *e, int64_t cycle, unsigned value);
const struct engine_output *engine_output(const struct engine *e);
void engine_state(const struct engine *e, int64_t out[ES_WORDS]);
/* The sweep index of station 0's next window (tests of its u32 wrap). */
void engine_set_index(struct engine *e, uint32_t index);

#endif
