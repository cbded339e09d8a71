/* What the core's modules call of each other; not part of the core API (core.h). */
#ifndef DUALSWEEP_INTERNAL_H
#define DUALSWEEP_INTERNAL_H

#include "core.h"
#include "frame.h"

/* protocol.PulseFlags */
#define FLAG_SEEN        0x01u
#define FLAG_MULTIPLE    0x02u
#define FLAG_OVERWRITTEN 0x04u
#define FLAG_NO_FALL     0x08u
#define FLAG_SOFTWARE    0x10u

/* protocol.StreamMode */
#define STREAM_OFF            0u
#define STREAM_PER_SWEEP      1u
#define STREAM_PER_REVOLUTION 2u
#define STREAM_PER_PULSE      3u   /* v1.2: SweepStart at each window's open, a Crossing per pulse */

/* Python's // and >> on ints round towards minus infinity; C's / and >> do not say so for negative
 * numbers, and the firmware's differences can be negative. */
static inline int64_t floor_div(int64_t a, int64_t b)
{
    int64_t q = a / b;
    return (a % b != 0 && (a < 0) != (b < 0)) ? q - 1 : q;
}
static inline int64_t floor_shift(int64_t a, unsigned bits)
{
    return a >= 0 ? a >> bits : -((-(a + 1) >> bits) + 1);
}
static inline int64_t abs64(int64_t a) { return a < 0 ? -a : a; }

/* Counter width of timer t: CT32B0, CT32B1 are 32-bit, CT16B0, CT16B1 16-bit (chip.TIMER_BITS). */
static inline unsigned timer_bits(unsigned t) { return t < 2 ? 32u : 16u; }

/* pulses.c */
void pulses_init(struct fw *fw);
void pulses_edge(struct fw *fw, const struct core_edge *e, struct core_pass *pass);
void pulses_candidate(struct fw *fw, unsigned s, int64_t rise, int64_t fall, unsigned flags, struct core_pass *pass);
/* 1 if the pulse lies in window w (and is now in its slot), else 0. */
int  pulses_slot(struct window *w, unsigned s, int64_t rise, int64_t fall, unsigned flags);

/* sync_lock.c */
void lock_init(struct fw *fw);
void lock_sync(struct fw *fw, unsigned s, int64_t t, unsigned axis, unsigned station, unsigned bit,
               struct core_pass *pass);
void lock_missed(struct fw *fw);

/* sweep_window.c */
void window_init(struct fw *fw);
void window_open(struct fw *fw, unsigned station, unsigned s, unsigned axis, int64_t t, struct core_pass *pass);
/* Per pulse: sensor s's pulse, just slotted into station's window, as its Crossing frame. */
void window_crossing(struct fw *fw, unsigned station, unsigned s, int64_t rise, int64_t fall, unsigned flags,
                     struct core_pass *pass);
/* SetStream switched to per pulse: a SweepStart for each window already open (by station). */
void window_announce_open(struct fw *fw, struct core_pass *pass);
void window_close(struct fw *fw, unsigned station, struct core_pass *pass);
/* MR1 fired: close the windows that have ended. */
void window_ended(struct fw *fw, struct core_pass *pass);
/* The open window that ends first (lowest station on a tie), or -1. */
int  window_first(const struct fw *fw);

/* commands.c */
void commands_status(struct fw *fw, int64_t now, struct core_pass *pass);
void commands_answer(struct fw *fw, const uint8_t *raw, int n, struct core_pass *pass);
int64_t commands_timer_wraps(const struct fw *fw, int64_t now);

/* output.c: frames of a pass, the TX ring */
/* The next seq for a frame about to be built (BoardSession.send numbers every frame). */
uint16_t output_take_seq(struct fw *fw);
/* A finished body (frame_finish) under seq into the pass. */
void output_emit(struct core_pass *pass, const uint8_t *body, unsigned body_len, uint16_t seq, unsigned type,
                 int64_t window_end);
/* Up to one FIFO's worth of the TX ring to the UART (Firmware._send_fifo). */
void output_send_fifo(struct fw *fw);

#endif
