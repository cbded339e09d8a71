/* The board engine (engine.h): chip.py's NVIC/CPU and peripherals.py's timers, GPIO and UART, statement
 * for statement, around the firmware core. Each function names the Python it mirrors; a difference in
 * order (of heap pushes, of pend/enter, of cycle charges) would change the bytes, so the structure is
 * kept even where C could fold it. The core's HAL calls land here at the cycle the Python firmware
 * makes the same chip call (engine.x). */
#include "engine.h"

#include <stdlib.h>
#include <string.h>

#include "core.h"

#define NEVER INT64_MAX             /* peripherals.NEVER: later than any event */
#define ENTRY_CYCLES 12
#define TAILCHAIN_CYCLES 6
#define EXIT_CYCLES 10
#define TC_READ_CYCLES 3
#define UART_READ_CYCLES 6
#define GPIO_EXTRA_PIN_CYCLES 12    /* firmware.py */
#define IR_CR0 0x10u
#define GPIO_PINS 12
#define MAX_SENSORS 16
#define FIFO_BYTES 16

enum { IRQ_CT16B0 = 41, IRQ_CT16B1 = 42, IRQ_CT32B0 = 43, IRQ_CT32B1 = 44, IRQ_UART = 46, IRQ_PIOINT2 = 54,
       IRQ_TABLE = 55 };
static const int TIMER_IRQ[4] = {IRQ_CT32B0, IRQ_CT32B1, IRQ_CT16B0, IRQ_CT16B1};
enum { EV_PIN, EV_MATCH, EV_THRE, EV_RX, EV_BOOT };  /* peripherals.py's event kinds */
enum { PH_PRE, PH_POST, PH_EXIT };

/* One queued event: the heap orders by (cycle, seq), seq unique, as Python's tuples. */
struct event {
    int64_t cycle;
    uint64_t seq;
    int32_t kind;
    int32_t a;
    int64_t b;                      /* PIN level, THRE generation, MATCH generation */
    int64_t c;                      /* MATCH value */
};

/* What one run() left for the board's line, bridge and trace stages (Board.advance's chip.tx_chunks and
 * firmware.trace). */
struct pass_output {
    size_t chunks;                  /* uart_send calls, each as (first start bit in sub-cycles, byte count) */
    int64_t *chunk;
    size_t nbytes;
    uint8_t *bytes;
    size_t traces;                  /* frames queued: seq, type, window end tick or -1, queued cycle, first
                                       byte index, length */
    int64_t *trace;
};

/* A frame on its way (board.py's open trace record). */
struct rec {
    int64_t seq, type, close_tick, queued_ps, first, last, start_ps, end_ps;
};

/* chip.py's cur list: [irq, prio, phase, end, entry start, entry end] */
struct ctx {
    int irq, prio, phase;
    int64_t end, entry_start, entry_end;
};

struct saved {
    struct ctx ctx;
    int64_t left;
};

#define SAVED_MAX 64                /* nesting needs strictly higher priority: at most 8 levels */

struct engine {
    struct engine_config cfg;
    /* peripherals.py */
    int64_t pr1;
    int64_t start[4], mask[4], ccr_at[4];
    uint32_t cr0[4], ir[4], ccr[4], mcr_int[4];
    uint64_t match_gen[4][4];
    uint8_t level[MAX_SENSORS];
    uint32_t gpio_ie, gpio_ris;
    int64_t gpio_ie_at;
    int64_t tx_free_sub;
    uint64_t thre_gen;
    int uart_thre, lsr_oe, booted;
    uint8_t rx_fifo[FIFO_BYTES];
    unsigned rx_len;
    struct event *heap;
    size_t heap_n, heap_cap;
    uint64_t seq;
    /* chip.py */
    int irq_order[6];
    int prio[IRQ_TABLE];
    uint32_t bit[IRQ_TABLE];
    int timer_of[IRQ_TABLE];
    int64_t read_cycles[IRQ_TABLE];
    uint32_t rand;
    uint32_t pending;
    int cur_valid;
    uint64_t cur_gen;               /* changes whenever cur is another context (Python's identity) */
    struct ctx cur;
    struct saved saved[SAVED_MAX];
    int saved_n;
    int64_t job_end;
    int job_action;
    int job_left_valid;
    int64_t job_left;
    int64_t handler_cycles;
    int64_t now, until;
    int failed;                     /* out of memory: stop */
    /* the firmware core and the cycle its HAL calls happen at */
    int64_t x;
    int trace_on;
    struct fw *fw;
    struct core_pass *pass;
    /* run()'s output */
    struct pass_output tx;
    size_t chunk_cap, bytes_cap, trace_cap;
    /* crystal.py: cycles before and in each one-second segment (the Python Crystal's integers) */
    int64_t *seg_start, *seg_count;
    size_t segs, seg_cap, seg_k;    /* seg_k: the segment of the last look-up */
    int64_t now_ps;
    /* bridge.py: bytes on their way to the bridge (stop-bit ps, byte) from q_head, its packet buffer */
    int64_t latency_ps, payload;
    int64_t *q_time;
    uint8_t *q_byte;
    size_t q_head, q_n, q_cap, q_byte_cap;
    uint8_t buf[512];
    int64_t buf_n;
    int64_t last_packet_ps;
    /* board.py's frame trace: records from rec_head, bytes counted on the line and at the host */
    struct rec *recs;
    size_t rec_head, rec_n, rec_cap;
    int64_t line_bytes, host_bytes;
    /* what engine_advance returns */
    struct engine_output out;
    size_t packet_cap, packet_bytes_cap, done_cap;
};

static _Thread_local struct engine *current;  /* the engine whose core runs now (the HAL's board) */

/* ---- growable buffers --------------------------------------------------------------------------- */
static int grow(void **p, size_t *cap, size_t need, size_t size)
{
    if (need <= *cap)
        return 0;
    size_t n = *cap ? *cap : 64;
    while (n < need)
        n *= 2;
    void *q = realloc(*p, n * size);
    if (!q)
        return -1;
    *p = q;
    *cap = n;
    return 0;
}

/* ---- the event heap (heapq's order: (cycle, seq)) --------------------------------------------- */
static int before(const struct event *a, const struct event *b)
{
    return a->cycle < b->cycle || (a->cycle == b->cycle && a->seq < b->seq);
}

static void push(struct engine *e, int64_t cycle, int kind, int a, int64_t b, int64_t c)
{
    if (grow((void **)&e->heap, &e->heap_cap, e->heap_n + 1, sizeof *e->heap)) {
        e->failed = 1;
        return;
    }
    struct event ev = {cycle, ++e->seq, kind, a, b, c};
    size_t i = e->heap_n++;
    while (i) {
        size_t parent = (i - 1) / 2;
        if (!before(&ev, &e->heap[parent]))
            break;
        e->heap[i] = e->heap[parent];
        i = parent;
    }
    e->heap[i] = ev;
}

static struct event pop(struct engine *e)
{
    struct event top = e->heap[0];
    struct event last = e->heap[--e->heap_n];
    size_t n = e->heap_n, i = 0;
    for (;;) {
        size_t child = 2 * i + 1;
        if (child >= n)
            break;
        if (child + 1 < n && before(&e->heap[child + 1], &e->heap[child]))
            child++;
        if (!before(&e->heap[child], &last))
            break;
        e->heap[i] = e->heap[child];
        i = child;
    }
    if (n)
        e->heap[i] = last;
    return top;
}

static inline int64_t heap_first(const struct engine *e) { return e->heap_n ? e->heap[0].cycle : NEVER; }

/* Python's floor division and modulo (the divisor is positive here). */
static inline int64_t fdiv(int64_t a, int64_t b)
{
    int64_t q = a / b;
    return (a % b != 0 && a < 0) ? q - 1 : q;
}
static inline int64_t fmod_pos(int64_t a, int64_t b) { int64_t r = a % b; return r < 0 ? r + b : r; }

/* ---- peripherals.py: registers ------------------------------------------------------------------ */
static uint32_t tc(const struct engine *e, int t, int64_t cycle)
{
    if (cycle < e->start[t])
        return 0;
    return (uint32_t)(((cycle - e->start[t]) / e->pr1) & e->mask[t]);
}

static void schedule_match(struct engine *e, int t, int k, int64_t value, int64_t cycle)
{
    int64_t n_now = fdiv(cycle - e->start[t], e->pr1);
    int64_t span = e->mask[t] + 1;
    int64_t n = n_now + 1 + fmod_pos(value - n_now - 1, span);
    push(e, e->start[t] + n * e->pr1, EV_MATCH, t * 4 + k, (int64_t)e->match_gen[t][k], value);
}

static void set_match(struct engine *e, int t, int k, int64_t value, int interrupt, int64_t cycle)
{
    e->match_gen[t][k]++;
    if (interrupt)
        e->mcr_int[t] |= 1u << k;
    else
        e->mcr_int[t] &= ~(1u << k);
    schedule_match(e, t, k, value, cycle);
}

static void set_capture(struct engine *e, int t, int rising, int falling, int interrupt, int64_t cycle)
{
    e->ccr[t] = (uint32_t)(rising | falling << 1 | interrupt << 2);
    e->ccr_at[t] = cycle;
}

static uint32_t gpio_levels(const struct engine *e)
{
    uint32_t levels = 0;
    for (int p = 0; p < GPIO_PINS; p++)
        if (e->level[4 + p])
            levels |= 1u << p;
    return levels;
}

/* TxLine.load + Peripherals.uart_send */
static void uart_send(struct engine *e, int64_t cycle, const uint8_t *data, unsigned n)
{
    int64_t scale = e->cfg.uart_scale, byte_sub = e->cfg.uart_byte_sub;
    int64_t start = cycle * scale > e->tx_free_sub ? cycle * scale : e->tx_free_sub;
    e->tx_free_sub = start + (int64_t)n * byte_sub;
    int64_t empty_at = -fdiv(-(start + ((int64_t)n - 1) * byte_sub), scale);
    if (empty_at < cycle)
        empty_at = cycle;
    struct pass_output *o = &e->tx;
    if (grow((void **)&o->chunk, &e->chunk_cap, 2 * (o->chunks + 1), sizeof *o->chunk)
        || grow((void **)&o->bytes, &e->bytes_cap, o->nbytes + n, 1)) {
        e->failed = 1;
        return;
    }
    o->chunk[2 * o->chunks] = start;
    o->chunk[2 * o->chunks + 1] = n;
    o->chunks++;
    memcpy(o->bytes + o->nbytes, data, n);
    o->nbytes += n;
    e->thre_gen++;
    push(e, empty_at, EV_THRE, 0, (int64_t)e->thre_gen, 0);
}

/* ---- the core's HAL ------------------------------------------------------------------------------ */
void hal_set_match(unsigned k, uint32_t value) { set_match(current, 0, (int)k, value, 1, current->x); }
uint32_t hal_tc0(void) { return tc(current, 0, current->x); }
uint32_t hal_ir0(void) { return current->ir[0]; }
void hal_uart_send(const uint8_t *data, unsigned n) { uart_send(current, current->x, data, n); }

/* ---- chip.py ------------------------------------------------------------------------------------- */
static void pend(struct engine *e, int irq, int64_t x);
static void thread_poll(struct engine *e, int64_t x);

static int64_t jitter(struct engine *e)
{
    if (!e->cfg.irq_jitter_cycles)
        return 0;
    uint32_t r = e->rand;
    r ^= r << 13;
    r ^= r >> 17;
    r ^= r << 5;
    e->rand = r;
    return (int64_t)(r % (uint32_t)(e->cfg.irq_jitter_cycles + 1));
}

static void enter(struct engine *e, int irq, int64_t x, int64_t cycles)
{
    e->pending &= ~e->bit[irq];
    int64_t read = e->read_cycles[irq];
    e->cur = (struct ctx){irq, e->prio[irq], PH_PRE, x + cycles + read, x, x + cycles};
    e->cur_valid = 1;
    e->cur_gen++;
    e->handler_cycles += cycles + read;
}

static void pend(struct engine *e, int irq, int64_t x)
{
    int64_t ws = e->cfg.flash_wait_states;
    e->pending |= e->bit[irq];
    if (!e->cur_valid) {
        if (e->job_end != NEVER) {  /* preempt the main loop */
            e->job_left = e->job_end - x;
            e->job_left_valid = 1;
            e->job_end = NEVER;
            enter(e, irq, x, ENTRY_CYCLES + ws + jitter(e));
        } else if (!e->job_left_valid) {  /* asleep in WFI */
            enter(e, irq, x, ENTRY_CYCLES + ws);
        }
        return;
    }
    struct ctx *cur = &e->cur;
    int p = e->prio[irq];
    if (cur->phase == PH_PRE && x < cur->entry_end) {
        /* late arrival during entry */
        if (p < cur->prio || (p == cur->prio && x == cur->entry_start && irq < cur->irq)) {
            e->pending = (e->pending | e->bit[cur->irq]) & ~e->bit[irq];
            int64_t read = e->read_cycles[irq];
            e->handler_cycles += read - (cur->end - cur->entry_end);
            cur->irq = irq;
            cur->prio = p;
            cur->end = cur->entry_end + read;
        }
    } else if (cur->phase == PH_EXIT) {
        int target = e->saved_n ? e->saved[e->saved_n - 1].ctx.prio : 256;
        if (p < target) {  /* pop preemption */
            e->handler_cycles -= cur->end - x;
            enter(e, irq, x, TAILCHAIN_CYCLES + ws);
        }
    } else if (p < cur->prio) {  /* nest */
        if (e->saved_n == SAVED_MAX) {
            e->failed = 1;
            return;
        }
        e->saved[e->saved_n++] = (struct saved){*cur, cur->end - x};
        enter(e, irq, x, ENTRY_CYCLES + ws + jitter(e));
    }
}

/* Peripherals._event */
static void event(struct engine *e, const struct event *ev)
{
    int64_t x = ev->cycle;
    int a = ev->a;
    switch (ev->kind) {
    case EV_PIN: {
        int b = (int)ev->b;
        e->level[a] = (uint8_t)b;
        if (a < 4) {
            uint32_t ccr = e->ccr[a];
            if ((ccr & (b ? 1u : 2u)) && x >= e->ccr_at[a]) {
                e->cr0[a] = x >= e->start[a] ? (uint32_t)(((x - e->start[a]) / e->pr1) & e->mask[a]) : 0;
                if (ccr & 4u) {
                    e->ir[a] |= IR_CR0;
                    pend(e, TIMER_IRQ[a], x);
                }
            }
        } else if ((e->gpio_ie >> (a - 4) & 1u) && x >= e->gpio_ie_at) {
            e->gpio_ris |= 1u << (a - 4);
            pend(e, IRQ_PIOINT2, x);
        }
        break;
    }
    case EV_MATCH: {
        int t = a / 4, k = a % 4;
        if ((uint64_t)ev->b != e->match_gen[t][k])
            return;  /* MR was rewritten since */
        schedule_match(e, t, k, ev->c, x);  /* matches again after a full wrap */
        e->ir[t] |= 1u << k;
        if (e->mcr_int[t] >> k & 1u)
            pend(e, TIMER_IRQ[t], x);
        break;
    }
    case EV_THRE:
        if ((uint64_t)ev->b == e->thre_gen) {
            e->uart_thre = 1;
            pend(e, IRQ_UART, x);
        }
        break;
    case EV_RX:
        if (!e->booted)
            return;
        if (e->rx_len < FIFO_BYTES)
            e->rx_fifo[e->rx_len++] = (uint8_t)a;
        else
            e->lsr_oe = 1;
        pend(e, IRQ_UART, x);
        break;
    default: {  /* the reset: Firmware.boot (boot_peripherals, then core_boot), then the main loop */
        e->booted = 1;
        const struct engine_config *c = &e->cfg;
        int64_t gap = c->timer_start_gap_cycles;
        for (int t = 0; t < 4; t++)
            e->start[t] = x + t * gap;
        int64_t at = x + 4 * gap + 16;
        uint32_t offset[4] = {0, 0, 0, 0};
        for (int t = 1; t < 4; t++) {  /* back-to-back TC reads */
            uint64_t ta = tc(e, 0, at), tb = tc(e, t, at + TC_READ_CYCLES);
            offset[t] = (uint32_t)((tb - ta - (uint64_t)(TC_READ_CYCLES / e->pr1)) & (uint64_t)e->mask[t]);
            at += 2 * TC_READ_CYCLES;
        }
        int n = (int)c->sensor_count;
        for (int t = 0; t < (n < 4 ? n : 4); t++)
            set_capture(e, t, 1, 1, 1, at);
        set_match(e, 0, 0, 0, 1, at);
        if (n > 4) {
            e->gpio_ie = (1u << (n - 4)) - 1;
            e->gpio_ie_at = at;
        }
        e->x = at;
        core_boot(e->fw, offset);
        thread_poll(e, x);
    }
    }
}

/* Firmware.timer_irq's / gpio_irq's / uart_irq's cycles, around the core's handlers. */
static int64_t timer_irq(struct engine *e, int64_t x, int t, uint32_t ir, uint32_t cr0, unsigned pin,
                         uint32_t tc0, uint32_t ir0)
{
    e->x = x;
    core_timer_irq(e->fw, (unsigned)t, ir, cr0, pin, tc0, ir0);
    int64_t cycles = ir & IR_CR0 ? e->cfg.capture_handler_cycles : 0;
    if (ir & 0x0Fu)
        cycles += e->cfg.match_handler_cycles;
    return cycles ? cycles : e->cfg.match_handler_cycles;
}

/* Chip._snapshot */
static int64_t snapshot(struct engine *e, int irq, int64_t x)
{
    e->pending &= ~e->bit[irq];
    e->x = x;
    if (irq == IRQ_PIOINT2) {
        uint32_t mis = e->gpio_ris;
        e->gpio_ris = 0;
        core_gpio_irq(e->fw, mis, gpio_levels(e), tc(e, 0, x), e->ir[0]);
        int pins = __builtin_popcount(mis & ((1u << GPIO_PINS) - 1));
        return e->cfg.gpio_handler_cycles + GPIO_EXTRA_PIN_CYCLES * (pins > 1 ? pins - 1 : 0);
    }
    uint8_t rx[FIFO_BYTES];
    unsigned n = e->rx_len;
    memcpy(rx, e->rx_fifo, n);
    e->rx_len = 0;
    int thre = e->uart_thre, overrun = e->lsr_oe;
    e->uart_thre = 0;
    e->lsr_oe = 0;
    core_uart_irq(e->fw, rx, n, thre, overrun);
    return e->cfg.uart_handler_cycles;
}

/* The main loop pass's completion action: its frames into the TX ring (NativeFirmware._queue). */
static void queue_frames(struct engine *e, int64_t at)
{
    e->x = at;
    if (!e->trace_on) {
        core_queue_frames(e->fw, e->pass);
        return;
    }
    struct pass_output *o = &e->tx;
    for (unsigned i = 0; i < e->pass->count; i++) {
        int64_t first = (int64_t)e->fw->tx_queued;
        if (core_queue_frame(e->fw, e->pass, i)) {
            if (grow((void **)&o->trace, &e->trace_cap, 6 * (o->traces + 1), sizeof *o->trace)) {
                e->failed = 1;
                return;
            }
            const struct core_frame *f = &e->pass->frame[i];
            int64_t *r = o->trace + 6 * o->traces++;
            r[0] = f->seq;
            r[1] = CORE_FRAME_TYPE(f);
            r[2] = f->window_end;
            r[3] = at;
            r[4] = first;
            r[5] = f->len;
        }
    }
    core_queue_done(e->fw, e->pass);
}

/* Firmware.main_next through the core: 0 = WFI, else 1 with the pass's cost and whether it has frames. */
static int main_next(struct engine *e, int64_t x, int64_t *cost, int *action)
{
    e->x = x;
    unsigned steps = core_main_pass(e->fw, e->pass);
    if (!steps)
        return 0;
    const struct core_pass *p = e->pass;
    *cost = (int64_t)steps * e->cfg.main_edge_cycles;
    *action = p->count || p->lost;
    if (*action) {
        int64_t size = p->lost_bytes;
        for (unsigned i = 0; i < p->count; i++)
            size += p->frame[i].len;
        *cost += (int64_t)(p->count + p->lost) * e->cfg.main_frame_cycles + e->cfg.main_byte_cycles * size;
    }
    return 1;
}

/* Chip._thread_poll */
static void thread_poll(struct engine *e, int64_t x)
{
    if (e->cur_valid || e->job_end != NEVER || e->job_left_valid)
        return;
    for (;;) {
        int64_t cost;
        int action;
        if (!main_next(e, x, &cost, &action))
            return;  /* WFI */
        int64_t end = x + cost;
        if (end >= e->until || heap_first(e) <= end) {
            e->job_end = end;
            e->job_action = action;
            return;
        }
        if (action)
            queue_frames(e, end);
        x = end;
    }
}

/* Chip._return */
static void ret(struct engine *e, int64_t x)
{
    if (e->saved_n) {
        struct saved s = e->saved[--e->saved_n];
        s.ctx.end = x + s.left;
        e->cur = s.ctx;
        e->cur_gen++;
    } else {
        e->cur_valid = 0;
        e->cur_gen++;
        if (e->job_left_valid) {
            e->job_end = x + e->job_left;
            e->job_left_valid = 0;
        } else {
            thread_poll(e, x);
        }
    }
}

/* Chip._cpu_step */
static void cpu_step(struct engine *e, int64_t x)
{
    int64_t ws = e->cfg.flash_wait_states;
    if (!e->cur_valid) {  /* the main loop's job is done */
        int action = e->job_action;
        e->job_action = 0;
        e->job_end = NEVER;
        if (action)
            queue_frames(e, x);
        thread_poll(e, x);
        return;
    }
    uint64_t gen = e->cur_gen;
    int phase = e->cur.phase;
    if (phase == PH_PRE) {
        int irq = e->cur.irq;
        int t = e->timer_of[irq];
        int64_t body;
        if (t >= 0) {
            e->pending &= ~e->bit[irq];
            uint32_t tir = e->ir[t];
            e->ir[t] = 0;
            uint32_t tc0 = x >= e->start[0] ? (uint32_t)((x - e->start[0]) / e->pr1) : 0;
            body = timer_irq(e, x, t, tir, e->cr0[t], e->level[t], tc0, e->ir[0] | (t == 0 ? tir : 0));
        } else {
            body = snapshot(e, irq, x);
        }
        int64_t rest = body - e->read_cycles[irq];
        if (rest < 1)
            rest = 1;
        /* the handler's register writes cannot replace cur (they only queue events): gen is unchanged */
        e->cur.phase = PH_POST;
        e->cur.end = x + rest;
        e->handler_cycles += rest;
        x += rest;
        if (x >= e->until || heap_first(e) <= x || e->cur_gen != gen)
            return;
        phase = PH_POST;
    }
    if (phase == PH_POST) {
        uint32_t p = e->pending;
        if (p) {
            int best = e->irq_order[__builtin_ctz(p)];
            if (e->prio[best] < (e->saved_n ? e->saved[e->saved_n - 1].ctx.prio : 256)) {
                enter(e, best, x, TAILCHAIN_CYCLES + ws);
                return;
            }
        }
        e->handler_cycles += EXIT_CYCLES;
        int64_t done = x + EXIT_CYCLES;
        if (done < e->until && heap_first(e) > done) {
            ret(e, done);
        } else {
            e->cur.phase = PH_EXIT;
            e->cur.end = done;
        }
    } else {
        ret(e, x);
    }
}

/* Chip.run */
static void run(struct engine *e, int64_t until)
{
    e->until = until;
    while (!e->failed) {
        int64_t cpu = e->cur_valid ? e->cur.end : e->job_end;
        if (e->heap_n && e->heap[0].cycle <= cpu) {
            if (e->heap[0].cycle >= until)
                break;
            struct event ev = pop(e);
            event(e, &ev);
        } else {
            if (cpu >= until)
                break;
            cpu_step(e, cpu);
        }
    }
    e->now = until;
}

/* ---- API ------------------------------------------------------------------------------------------ */
struct engine *engine_new(const struct engine_config *config, const uint8_t *params_block, uint64_t jitter_seed,
                          int trace)
{
    struct engine *e = calloc(1, sizeof *e);
    if (!e)
        return NULL;
    e->fw = calloc(1, sizeof *e->fw);
    e->pass = malloc(sizeof *e->pass);
    if (!e->fw || !e->pass) {
        engine_free(e);
        return NULL;
    }
    e->cfg = *config;
    e->trace_on = trace;
    e->pr1 = config->prescaler + 1;
    for (int t = 0; t < 4; t++) {
        e->start[t] = NEVER;
        e->ccr_at[t] = NEVER;
        e->mask[t] = t < 2 ? 0xFFFFFFFFll : 0xFFFFll;
    }
    e->gpio_ie_at = NEVER;
    /* the NVIC's service order: by (priority, IRQ number) */
    int irqs[6] = {IRQ_CT16B0, IRQ_CT16B1, IRQ_CT32B0, IRQ_CT32B1, IRQ_UART, IRQ_PIOINT2};
    for (int i = 0; i < IRQ_TABLE; i++) {
        e->prio[i] = 256;
        e->timer_of[i] = -1;
    }
    for (int i = 0; i < 6; i++) {
        int irq = irqs[i];
        e->prio[irq] = (int)(irq == IRQ_UART ? config->uart_irq_priority
                             : irq == IRQ_PIOINT2 ? config->gpio_irq_priority : config->timer_irq_priority);
    }
    for (int i = 0; i < 6; i++)  /* insertion sort: stable, keys distinct */
        e->irq_order[i] = irqs[i];
    for (int i = 1; i < 6; i++)
        for (int j = i; j > 0; j--) {
            int a = e->irq_order[j - 1], b = e->irq_order[j];
            if (e->prio[a] > e->prio[b] || (e->prio[a] == e->prio[b] && a > b)) {
                e->irq_order[j - 1] = b;
                e->irq_order[j] = a;
            }
        }
    for (int rank = 0; rank < 6; rank++)
        e->bit[e->irq_order[rank]] = 1u << rank;
    for (int t = 0; t < 4; t++) {
        e->timer_of[TIMER_IRQ[t]] = t;
        e->read_cycles[TIMER_IRQ[t]] = config->capture_read_cycles;
    }
    e->read_cycles[IRQ_UART] = UART_READ_CYCLES;
    e->read_cycles[IRQ_PIOINT2] = config->gpio_read_cycles;
    e->latency_ps = config->usb_latency_timer_ms * 1000000000ll;
    e->payload = config->usb_packet_bytes - 2;  /* bridge.py STATUS_BYTES */
    e->rand = (uint32_t)jitter_seed ? (uint32_t)jitter_seed : 0x9E3779B9u;
    e->job_end = NEVER;
    struct fw_params params;
    memcpy(&params, params_block, sizeof params);
    current = e;
    core_init(e->fw, &params);
    push(e, config->boot_cycles, EV_BOOT, 0, 0, 0);
    if (e->failed) {
        engine_free(e);
        return NULL;
    }
    return e;
}

void engine_free(struct engine *e)
{
    if (!e)
        return;
    free(e->heap);
    free(e->tx.chunk);
    free(e->tx.bytes);
    free(e->tx.trace);
    free(e->seg_start);
    free(e->seg_count);
    free(e->q_time);
    free(e->q_byte);
    free(e->recs);
    free(e->out.packet);
    free(e->out.packet_bytes);
    free(e->out.done);
    free(e->fw);
    free(e->pass);
    free(e);
}

/* ---- crystal.py ------------------------------------------------------------------------------------ */
#define SEGMENT_PS 1000000000000ll

/* Crystal.cycle_at: PCLK edges in (0, t]; t's segment must be in the table (else failed = 2). */
static int64_t cycle_at(struct engine *e, int64_t t)
{
    size_t k = (size_t)(t / SEGMENT_PS);
    if (k >= e->segs) {
        e->failed = 2;
        return 0;
    }
    int64_t dt = t - (int64_t)k * SEGMENT_PS;
    return e->seg_start[k] + (int64_t)((__int128)dt * e->seg_count[k] / SEGMENT_PS);
}

/* Crystal.edge_ps: the time of PCLK edge number c (the first t with cycle_at(t) = c). */
static int64_t edge_ps(struct engine *e, int64_t c)
{
    size_t k = e->seg_k < e->segs ? e->seg_k : 0;
    while (k < e->segs && c >= e->seg_start[k + 1])
        k++;
    while (k > 0 && c < e->seg_start[k])
        k--;
    if (k >= e->segs) {  /* beyond the table: its segment's frequency is not known */
        e->failed = 2;
        return 0;
    }
    e->seg_k = k;
    /* ceil((c - start) * SEGMENT_PS / count): the numerator is >= 0 for the cycles the board has */
    __int128 num = (__int128)(c - e->seg_start[k]) * SEGMENT_PS;
    int64_t q = (int64_t)(num / e->seg_count[k]) + (num % e->seg_count[k] > 0);
    return (int64_t)k * SEGMENT_PS + q;
}

static inline int64_t ceil_div(int64_t a, int64_t b) { return -fdiv(-a, b); }

/* ---- bridge.py ------------------------------------------------------------------------------------- */
static int emit_packet(struct engine *e, int64_t arrival, const uint8_t *data, int64_t n)
{
    struct engine_output *o = &e->out;
    if (grow((void **)&o->packet, &e->packet_cap, 2 * (o->packets + 1), sizeof *o->packet)
        || grow((void **)&o->packet_bytes, &e->packet_bytes_cap, o->nbytes + (size_t)n, 1)) {
        e->failed = 1;
        return -1;
    }
    o->packet[2 * o->packets] = arrival;
    o->packet[2 * o->packets + 1] = n;
    o->packets++;
    memcpy(o->packet_bytes + o->nbytes, data, (size_t)n);
    o->nbytes += (size_t)n;
    return 0;
}

/* UsbBridge._timer: latency-timer expiries strictly before before_ps. */
static void bridge_timer(struct engine *e, int64_t before_ps)
{
    int64_t expiry = e->last_packet_ps + e->latency_ps;
    if (expiry >= before_ps)
        return;
    if (e->buf_n) {
        emit_packet(e, expiry, e->buf, e->buf_n);
        e->buf_n = 0;
        e->last_packet_ps = expiry;
    }
    e->last_packet_ps += (before_ps - 1 - e->last_packet_ps) / e->latency_ps * e->latency_ps;
}

/* UsbBridge.push, one byte: its stop bit reaches the bridge at t. */
static void bridge_push(struct engine *e, int64_t t, uint8_t byte)
{
    if (e->q_head && e->q_head == e->q_n) {  /* all taken: start the queue over */
        e->q_head = e->q_n = 0;
    }
    if (grow((void **)&e->q_time, &e->q_cap, e->q_n + 1, sizeof *e->q_time)
        || grow((void **)&e->q_byte, &e->q_byte_cap, e->q_n + 1, 1)) {
        e->failed = 1;
        return;
    }
    e->q_time[e->q_n] = t;
    e->q_byte[e->q_n++] = byte;
}

/* UsbBridge.release: packets that reach the host before until_ps. The Python bridge keeps each push as
 * a chunk; byte by byte the same packets come of it (a bisect bounded by a chunk's end stops where the
 * next chunk's first step would). */
static void bridge_release(struct engine *e, int64_t until_ps)
{
    while (e->q_head < e->q_n) {
        int64_t t = e->q_time[e->q_head];
        if (t >= until_ps)
            break;
        if (t > e->last_packet_ps + e->latency_ps)
            bridge_timer(e, t);
        /* bytes that arrive before the next timer expiry and fit the packet go in at once */
        int64_t bound = e->last_packet_ps + e->latency_ps;
        if (until_ps - 1 < bound)
            bound = until_ps - 1;
        while (e->q_head < e->q_n && e->buf_n < e->payload && e->q_time[e->q_head] <= bound)
            e->buf[e->buf_n++] = e->q_byte[e->q_head++];
        if (e->buf_n == e->payload) {
            e->last_packet_ps = e->q_time[e->q_head - 1];
            emit_packet(e, e->last_packet_ps, e->buf, e->buf_n);
            e->buf_n = 0;
        }
    }
    bridge_timer(e, until_ps);
}

/* ---- board.py's frame trace --------------------------------------------------------------------------- */
/* Board._trace_queued */
static void trace_queued(struct engine *e)
{
    const struct pass_output *tx = &e->tx;
    if (e->rec_head && e->rec_head == e->rec_n)
        e->rec_head = e->rec_n = 0;
    if (grow((void **)&e->recs, &e->rec_cap, e->rec_n + tx->traces, sizeof *e->recs)) {
        e->failed = 1;
        return;
    }
    for (size_t i = 0; i < tx->traces; i++) {
        const int64_t *r = tx->trace + 6 * i;
        struct rec *rec = &e->recs[e->rec_n++];
        rec->seq = r[0];
        rec->type = r[1];
        rec->close_tick = r[2];  /* Board makes it ps: a window may end far ahead of the crystal table */
        rec->queued_ps = edge_ps(e, r[3]);
        rec->first = r[4];
        rec->last = r[4] + r[5] - 1;
        rec->start_ps = rec->end_ps = -1;
    }
}

/* Board._trace_line: a chunk's first start bit and each byte's stop bit. */
static void trace_line(struct engine *e, int64_t start_ps, const int64_t *ends_ps, int64_t count)
{
    int64_t begin = e->line_bytes, end = begin + count;
    for (size_t i = e->rec_head; i < e->rec_n; i++) {
        struct rec *rec = &e->recs[i];
        if (rec->first >= end)
            break;
        if (rec->first >= begin)
            rec->start_ps = rec->first == begin ? start_ps : ends_ps[rec->first - begin - 1];
        if (begin <= rec->last && rec->last < end)
            rec->end_ps = ends_ps[rec->last - begin];
    }
    e->line_bytes = end;
}

/* Board._trace_delivered, for the packets from index `from` of this advance's output. */
static void trace_delivered(struct engine *e, size_t from)
{
    struct engine_output *o = &e->out;
    for (size_t p = from; p < o->packets; p++) {
        e->host_bytes += o->packet[2 * p + 1];
        while (e->rec_head < e->rec_n && e->recs[e->rec_head].last < e->host_bytes) {
            const struct rec *rec = &e->recs[e->rec_head++];
            if (grow((void **)&o->done, &e->done_cap, 8 * (o->dones + 1), sizeof *o->done)) {
                e->failed = 1;
                return;
            }
            int64_t *d = o->done + 8 * o->dones++;
            d[0] = rec->seq;
            d[1] = rec->type;
            d[2] = rec->close_tick;
            d[3] = rec->queued_ps;
            d[4] = rec->start_ps;
            d[5] = rec->end_ps;
            d[6] = o->packet[2 * p];
            d[7] = 0;
        }
    }
}

int engine_add_segments(struct engine *e, size_t n, const int64_t *counts)
{
    if (grow((void **)&e->seg_count, &e->seg_cap, e->segs + n + 1, sizeof *e->seg_count))
        return -1;
    size_t cap = e->seg_cap - 1;  /* seg_start has one more entry than seg_count */
    int64_t *starts = realloc(e->seg_start, (cap + 1) * sizeof *starts);
    if (!starts)
        return -1;
    e->seg_start = starts;
    if (!e->segs)
        e->seg_start[0] = 0;
    for (size_t i = 0; i < n; i++) {
        e->seg_count[e->segs] = counts[i];
        e->seg_start[e->segs + 1] = e->seg_start[e->segs] + counts[i];
        e->segs++;
    }
    return 0;
}

size_t engine_segments(const struct engine *e) { return e->segs; }

int engine_advance(struct engine *e, size_t n, const int64_t *time_ps, const int32_t *code, int64_t until_ps)
{
    if (e->failed)
        return -e->failed;
    current = e;
    e->out.packets = e->out.nbytes = e->out.dones = 0;
    e->tx.chunks = e->tx.nbytes = e->tx.traces = 0;
    /* Peripherals.pin_changes: each sampled at the next PCLK edge, after its synchroniser */
    int64_t capture = e->cfg.sync_delay_cycles, gpio = e->cfg.gpio_sync_cycles;
    for (size_t i = 0; i < n; i++) {
        int sensor = code[i] >> 1;
        push(e, cycle_at(e, time_ps[i]) + 1 + (sensor < 4 ? capture : gpio), EV_PIN, sensor, code[i] & 1, 0);
    }
    if (e->failed)
        return -e->failed;
    run(e, until_ps > 0 ? cycle_at(e, until_ps - 1) + 1 : 0);
    e->now_ps = until_ps;
    if (e->trace_on)
        trace_queued(e);
    int64_t scale = e->cfg.uart_scale, step = e->cfg.uart_byte_sub;
    const uint8_t *bytes = e->tx.bytes;
    int64_t ends[FIFO_BYTES];
    for (size_t c = 0; c < e->tx.chunks && !e->failed; c++) {
        int64_t first = e->tx.chunk[2 * c], count = e->tx.chunk[2 * c + 1];
        /* Crystal.spaced_edges_ps: each stop bit at the PCLK edge it falls on (rounded up) */
        for (int64_t i = 0; i < count; i++) {
            ends[i] = edge_ps(e, ceil_div(first + (i + 1) * step, scale));
            bridge_push(e, ends[i], bytes[i]);
        }
        if (e->trace_on)
            trace_line(e, edge_ps(e, ceil_div(first, scale)), ends, count);
        bytes += count;
    }
    if (e->failed)
        return -e->failed;
    bridge_release(e, until_ps);
    if (e->trace_on)
        trace_delivered(e, 0);
    return -e->failed;
}

int engine_rx_byte(struct engine *e, int64_t cycle, unsigned value)
{
    push(e, cycle, EV_RX, (int)value, 0, 0);
    return e->failed ? -1 : 0;
}

const struct engine_output *engine_output(const struct engine *e) { return &e->out; }


void engine_state(const struct engine *e, int64_t out[ES_WORDS])
{
    const struct fw *fw = e->fw;
    const struct station_lock *st0 = &fw->st[0];
    int64_t v[16] = {fw->edges, fw->overwritten, fw->syncs_ok, fw->syncs_rejected, fw->uart_overruns,
                     fw->master_high, st0->locked, st0->misses, st0->index, fw->stream, fw->seq,
                     (int64_t)(fw->ring_pushed - fw->ring_popped), (int64_t)(fw->cmd_pushed - fw->cmd_popped),
                     fw->tx_len, fw->tx_running, st0->period[0]};
    for (int i = 0; i < 16; i++)
        out[i] = v[i];
    for (unsigned k = 0; k < MAX_STATIONS; k++) {
        const struct station_lock *st = &fw->st[k];
        int64_t *o = out + ES_STATIONS + 5 * k;
        o[0] = st->locked;
        o[1] = st->misses;
        o[2] = st->index;
        o[3] = st->period[0];
        o[4] = st->cycle;
    }
    out[ES_INDEX_AXIS] = st0->index_axis;
    out[ES_AXIS1_PERIOD] = st0->period[1];
    int64_t dropped = 0;
    for (unsigned s = 0; s < fw->n && s < CORE_MAX_SENSORS; s++)
        dropped |= (int64_t)(fw->dropped[s] != 0) << s;
    out[ES_DROPPED] = dropped;
    out[ES_HANDLER_CYCLES] = e->handler_cycles;
    out[ES_START0] = e->start[0];
    out[ES_PR1] = e->pr1;
    out[ES_NOW] = e->now;
    out[ES_BOOTED] = e->booted;
    for (int t = 0; t < 4; t++)
        out[ES_CR0 + t] = e->cr0[t];
    out[ES_RX_FIFO_LEN] = e->rx_len;
    for (unsigned i = 0; i < FIFO_BYTES; i++)
        out[ES_RX_FIFO + i] = i < e->rx_len ? e->rx_fifo[i] : 0;
    out[ES_LSR_OE] = e->lsr_oe;
    out[ES_STATUS_TICKS] = fw->status_ticks;
    out[ES_TX_QUEUED] = (int64_t)fw->tx_queued;
}

void engine_set_index(struct engine *e, uint32_t index) { e->fw->st[0].index = index; }
