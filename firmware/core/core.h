/* The hardware-independent core of the tracked object's firmware: firmware_model/firmware.py (with
 * pulses.py, sync_lock.py, sweep_window.py, commands.py, broadcast.py, sync_spec.py) in C, decision
 * for decision and integer for integer.
 *
 * It is compiled twice: for the LPC1313 with firmware/hw as its HAL, and natively with the test shim
 * (tests/helpers/native_core.py) whose HAL is firmware_model's Python chip. What the Python firmware
 * gets from `self.chip` the core gets from the HAL below; what chip.py hands the Python handlers, the
 * hardware layer hands the core's entry points. C11, freestanding: no libc, no heap, no floating
 * point; times are int64 ticks of the 64-bit time base, wire counters wrap as u32 as on the wire.
 *
 * Concurrency on the chip: the handlers (core_*_irq) push into single-producer rings the main loop
 * pops, so the main loop needs no lock while interrupts run. The timer and GPIO handlers both push
 * edges, so they must not preempt each other (one priority, as the model's defaults). The model's
 * completion action is one instant, so core_queue_frames must run with the UART interrupt masked (it
 * moves the TX ring's length and checks the running flag the UART handler clears). A count a handler
 * makes while ResetCounters zeroes the counters may be lost; the model has no such instant.
 */
#ifndef DUALSWEEP_CORE_H
#define DUALSWEEP_CORE_H

#include <stdint.h>

#include "params.h"

/* ---- HAL: supplied by firmware/hw (on the chip) or by the native test shim ------------------- */
void     hal_set_match(unsigned k, uint32_t value);      /* CT32B0 MRk = value, MRkI set (k = 1..3)      */
uint32_t hal_tc0(void);                                  /* CT32B0 TC, read now                          */
uint32_t hal_ir0(void);                                  /* CT32B0 IR, read now (bit 0: MR0 wrap pending)*/
void     hal_uart_send(const uint8_t *data, unsigned n); /* n <= 16 bytes into the empty TX FIFO         */

/* ---- constants shared with the hardware layer ----------------------------------------------- */
#define CORE_IR_MR0 0x01u
#define CORE_IR_MR1 0x02u   /* the sweep window's end */
#define CORE_IR_MR2 0x04u   /* the Status deadline */
#define CORE_IR_MR3 0x08u   /* the next sync is late */
#define CORE_IR_CR0 0x10u

/* The sync pulse-pair code as inclusive tick windows (firmware_model/sync_spec.py, SyncSpec). */
struct sync_spec {
    int64_t p1_lo[2], p1_hi[2];     /* P1 width, by axis */
    int64_t sp_lo[4], sp_hi[4];     /* P1 rise -> P2 rise, by base station */
    int64_t p2_lo[2], p2_hi[2];     /* P2 width, by data bit */
    int64_t span;                   /* longest P1 rise -> P2 fall */
    int64_t p1_nominal[2];          /* P1's nominal width by axis: the timing reference */
};

/* One edge from a handler to the main loop (firmware.py's ring tuple). 12 bytes, word-aligned: the
 * int64's natural 8-byte alignment would pad each entry to 16, 256 bytes of the edge ring's 1 KB
 * (Cortex-M3 loads a 64-bit value from any word address). */
struct __attribute__((packed, aligned(4))) core_edge {
    int64_t tick;                   /* on the 64-bit time base */
    uint8_t sensor;
    uint8_t level;
    uint8_t lost;                   /* an edge before it was overwritten, or the ring had no room */
    uint8_t soft;                   /* PulseFlags.SOFTWARE for a GPIO timestamp, else 0 */
};
_Static_assert(sizeof(struct core_edge) == 12, "an edge ring entry is 12 bytes");

/* The broadcast receiver (firmware_model/broadcast.py). */
#define BROADCAST_PAYLOAD_BYTES 23u
struct broadcast_rx {
    uint32_t zeros;                 /* zeros in a row while hunting */
    int32_t  pos;                   /* payload bytes complete; -1 = hunting */
    uint32_t byte;
    uint32_t nbits;
    uint8_t  buf[BROADCAST_PAYLOAD_BYTES];
};

/* A Sweep frame with 16 sensors is 8 + 20 + 16 * 9 + 4 = 176 bytes, COBS adds 1, the delimiter 1. */
#define CORE_SWEEP_FRAME_MAX 178u

/* Base stations the board locks to at once: the sync code's station id 0..3 indexes them. */
#define MAX_STATIONS 4u
#define MAX_CYCLE    4u   /* time division: a station active one revolution in at most 4 */

/* One base station's lock (sync_lock.py StationLock). */
struct station_lock {
    int64_t  ev_time;               /* its last sync, for the merge of one sync seen by several sensors */
    int64_t  cand_time;
    int64_t  late;                  /* when its expected sync is late (MR3 is armed for the earliest) */
    int64_t  true_time[2];          /* last captured sync per axis */
    int64_t  pred_time[2];          /* last sync per axis, captured or coasted */
    int64_t  period[2];             /* ticks per rotor revolution, by axis */
    uint32_t revs_since[2];         /* cycles since true_time (coasted syncs count) */
    uint32_t good, misses;
    uint32_t cycle;                 /* revolutions from one active revolution to its next; 0 = not seen yet */
    uint32_t expect_axis;
    uint32_t index;                 /* sweep_index of its next window */
    int32_t  index_axis;
    int32_t  cand_axis;
    uint8_t  locked;
    struct broadcast_rx receiver;   /* bits of its syncs in sequence only */
};

/* One base station's sweep window and its per-sensor slots (sweep_window.py Window). To fit four in
 * the LPC1313's SRAM the slots are kept relative to the window's sync: a sensor's own sync capture as
 * an int16 offset (within MERGE_US of it: at most 7,200 ticks at PCLK <= 72 MHz), a pulse's rise and fall as u32 offsets (every edge a window
 * takes lies before its end, and MR1, a 32-bit match, ends a window within 2^32 ticks), the pulse
 * count saturated at 2 (only 0, 1 and more are told apart) and the width recomputed: the same
 * values and decisions as the Python firmware's int64 slots. */
#define SYNC_RISE_NONE INT16_MIN
#define SLOT_NO_FALL   0x80u        /* in slot_flags: the kept pulse has no fall (not a wire flag) */
struct window {
    int64_t  sync, start, end;
    int64_t  held_end;
    uint32_t period;                /* the station's period when it opened, as the Sweep sends it (u32) */
    uint32_t index;
    uint32_t held_len;              /* the held azimuth frame's payload bytes + 1; 0 = none */
    uint8_t  open;
    uint8_t  axis;
    int16_t  sync_rise[CORE_MAX_SENSORS];
    uint32_t slot_rise[CORE_MAX_SENSORS];
    uint32_t slot_fall[CORE_MAX_SENSORS];
    uint8_t  slot_count[CORE_MAX_SENSORS];
    uint8_t  slot_flags[CORE_MAX_SENSORS];
    /* per-revolution mode: the azimuth frame waits for the elevation one */
    uint8_t  held[CORE_SWEEP_FRAME_MAX];  /* header and payload, finished (seq, CRC) when it is sent */
};

/* A frame of a main-loop pass: its bytes are pass->buf[offset .. offset + len). */
struct core_frame {
    int64_t  window_end;            /* end tick of its sweep window, -1 for other types */
    uint32_t offset_type;           /* offset (low 24 bits) | protocol MessageType << 24: 16 bytes a frame */
    uint16_t len;                   /* COBS bytes and the delimiter */
    uint16_t seq;
};
#define CORE_FRAME_OFFSET(f) ((f)->offset_type & 0xFFFFFFu)
#define CORE_FRAME_TYPE(f)   ((f)->offset_type >> 24)
_Static_assert(PASS_BYTES_MAX <= 0x1000000u, "a pass's frame offsets fit 24 bits");

/* What one core_main_pass built, in the order sent. A frame that did not fit the pass's buffers
 * still took its seq and is counted in `lost`/`lost_bytes`: core_queue_frames counts it as a
 * frame the TX ring dropped (one UART overrun), as it would be unless the ring had room for it. */
struct core_pass {
    uint32_t count;                 /* frames in frame[] */
    uint32_t used;                  /* bytes in buf */
    uint32_t lost;
    uint32_t lost_bytes;
    struct core_frame frame[PASS_FRAMES_MAX];
    uint8_t  buf[PASS_BYTES_MAX];
};

/* The firmware's state: firmware.py's attributes, grouped by the module that owns them. */
struct fw {
    /* configuration (Firmware.__init__) */
    uint32_t n;                     /* sensors */
    uint32_t device;
    uint32_t pr1;                   /* prescaler + 1 */
    uint32_t pclk_hz, prescaler, baud, rotor_rate_mhz, firmware_version;
    uint32_t lock_syncs, unlock_misses, forward_broadcast;
    uint32_t edge_cap;              /* min(edge_buffer_entries, EDGE_RING_MAX) */
    uint32_t tx_cap;                /* min(tx_buffer_bytes, TX_RING_MAX) */
    int64_t  tick_hz;
    int64_t  period_nominal;
    int64_t  tolerance;             /* sync_tolerance_us in ticks */
    int64_t  merge;                 /* MERGE_US in ticks */
    struct sync_spec spec;

    /* time base and handlers -> main loop */
    volatile uint32_t master_high;  /* CT32B0 wraps counted by the MR0 interrupt */
    uint32_t offset[4];             /* TC_t - TC_CT32B0, measured at boot */
    uint8_t  last_level[CORE_MAX_SENSORS];
    uint8_t  dropped[CORE_MAX_SENSORS];
    struct core_edge ring[EDGE_RING_MAX];
    /* single producer (the handlers), single consumer (the main loop): each side writes only its own
     * index and counter; pushed - popped (u32) is the number of edges waiting */
    uint32_t ring_tail;             /* next free entry, handlers */
    uint32_t ring_head;             /* oldest entry, main loop */
    volatile uint32_t ring_pushed;
    volatile uint32_t ring_popped;
    volatile uint8_t window_due, status_due, timeout_due;

    /* counters (u32 on the wire) */
    volatile uint32_t edges, overwritten, uart_overruns;
    uint32_t syncs_ok, syncs_rejected;
    uint32_t wraps_base;            /* timer_wraps at the last ResetCounters */

    /* pulse assembly (pulses.py); -1 = none */
    int64_t  open_rise[CORE_MAX_SENSORS];
    int64_t  prev_rise[CORE_MAX_SENSORS];
    int64_t  prev_fall[CORE_MAX_SENSORS];
    uint8_t  prev_flags[CORE_MAX_SENSORS];

    /* sync lock (sync_lock.py) and sweep windows (sweep_window.py): one of each per base station */
    struct station_lock st[MAX_STATIONS];
    struct window win[MAX_STATIONS];

    /* output */
    uint32_t stream;                /* StreamMode */
    int64_t  status_ticks;
    int64_t  status_deadline;
    uint16_t seq;                   /* the seq of the next frame sent (BoardSession) */
    uint8_t  tx_buf[TX_RING_MAX];
    volatile uint32_t tx_head;      /* advanced by the UART handler */
    volatile uint32_t tx_len;       /* bytes waiting; see core_queue_frames */
    volatile uint8_t tx_running;
    uint64_t tx_queued;             /* bytes that ever entered the TX ring */

    /* command reception (UART handler -> main loop) */
    uint8_t  cmd_buf[CMD_FRAME_MAX];
    uint32_t cmd_len;
    uint8_t  cmd_discarding;
    uint8_t  cmd_queue[CMD_QUEUE_MAX][CMD_FRAME_MAX];
    int32_t  cmd_queue_len[CMD_QUEUE_MAX];   /* -1: a frame stopped at CMD_FRAME_MAX bytes (BAD_FRAME) */
    /* single producer (the UART handler), single consumer (the main loop), as the edge ring */
    volatile uint32_t cmd_pushed;
    volatile uint32_t cmd_popped;
};

/* ---- entry points ---------------------------------------------------------------------------- */
/* Firmware.__init__: the state for a board with parameters *p (already checked against the maxima). */
void core_init(struct fw *fw, const struct fw_params *p);
/* The end of Firmware.boot: hw started the timers, measured their offsets (TC_t - TC_CT32B0, masked to
 * each timer's width), armed the captures, MR0 = 0 and the GPIO pins; this arms the Status deadline (MR2). */
void core_boot(struct fw *fw, const uint32_t offset[4]);

/* Handlers, with what the registers held at the read point (Firmware.timer_irq, gpio_irq, uart_irq).
 * core_timer_irq: timer t (0 CT32B0, 1 CT32B1, 2 CT16B0, 3 CT16B1), its IR (already cleared by hw),
 * CR0, the CAP0 pin's level, and CT32B0's TC and IR (for t = 0 with this handler's own IR bits). */
void core_timer_irq(struct fw *fw, unsigned t, uint32_t ir, uint32_t cr0, unsigned pin,
                    uint32_t tc0, uint32_t ir0);
/* core_gpio_irq: GPIO2 MIS (pending pins, cleared by hw), DATA (levels), CT32B0's TC and IR. */
void core_gpio_irq(struct fw *fw, uint32_t mis, uint32_t levels, uint32_t tc0, uint32_t ir0);
/* core_uart_irq: the n bytes read from RBR, whether THRE was pending, whether LSR.OE was set. */
void core_uart_irq(struct fw *fw, const uint8_t *rx, unsigned n, int thre, int overrun);

/* Main loop: Firmware.main_next split in two. core_main_pass returns the number of work steps it did
 * (each `cost += step` of main_next; 0 = nothing to do: WFI) and leaves its frames in pass;
 * core_queue_frames is the completion action (Firmware._queue_frames): the frames into the TX ring,
 * the UART kicked if idle. */
int      core_has_work(const struct fw *fw);
unsigned core_main_pass(struct fw *fw, struct core_pass *pass);
void     core_queue_frames(struct fw *fw, const struct core_pass *pass);

/* ---- also public: the pieces the tests and the hardware layer use ----------------------------- */
/* core_queue_frames for frame i only: 1 if it entered the TX ring, 0 if it was dropped (counted). */
int      core_queue_frame(struct fw *fw, const struct core_pass *pass, unsigned i);
/* The rest of core_queue_frames after each frame went through core_queue_frame: count the frames lost
 * in the pass, kick the UART if it is idle. */
void     core_queue_done(struct fw *fw, const struct core_pass *pass);
/* The 64-bit time base now (Firmware._now). */
int64_t  core_now(struct fw *fw);
/* The seq of the next frame the board sends (Firmware.tx_seq). */
unsigned core_tx_seq(const struct fw *fw);
/* The sync code's tick windows for a timer at tick_hz (sync_spec.build_sync_spec). */
void     core_sync_spec(struct sync_spec *spec, int64_t tick_hz);

#endif
