/* build_sync_spec and SyncSpec.classify, see sync_spec.h and core.h.
 *
 * protocol/sync_code.py states the code in seconds; the Python tables round each bound to integer
 * nanoseconds first, which are these constants (a test checks the tables against build_sync_spec
 * for many clocks), so the firmware needs no floating point. */
#include "sync_spec.h"

#define NS_PER_S 1000000000
/* nominal -/+ tolerance (8 us for widths and spacings), ns */
static const int64_t p1_ns[2][2] = {{52000, 68000}, {92000, 108000}};      /* 60, 100 us by axis */
static const int64_t spacing_ns[4][2] = {{142000, 158000}, {192000, 208000},
                                         {242000, 258000}, {292000, 308000}}; /* 150..300 us by station */
static const int64_t p2_ns[2][2] = {{22000, 38000}, {42000, 58000}};        /* 30, 50 us by bit */
static const int64_t p1_nominal_ns[2] = {60000, 100000};

/* sync_spec._window: floor of the low bound less a tick, ceiling of the high bound plus a tick, so
 * the timer's own quantisation never rejects a pulse inside the tolerance. */
static void window(int64_t *lo, int64_t *hi, const int64_t ns[2], int64_t tick_hz)
{
    int64_t l = ns[0] * tick_hz / NS_PER_S - 1;  /* non-negative operands: / is Python's // */
    *lo = l > 1 ? l : 1;
    *hi = (ns[1] * tick_hz + NS_PER_S - 1) / NS_PER_S + 1;
}

void core_sync_spec(struct sync_spec *spec, int64_t tick_hz)
{
    int64_t sp_max = 0, p2_max = 0;
    for (unsigned a = 0; a < 2; a++) {
        window(&spec->p1_lo[a], &spec->p1_hi[a], p1_ns[a], tick_hz);
        spec->p1_nominal[a] = p1_nominal_ns[a] * tick_hz / NS_PER_S;
    }
    for (unsigned s = 0; s < 4; s++) {
        window(&spec->sp_lo[s], &spec->sp_hi[s], spacing_ns[s], tick_hz);
        if (spec->sp_hi[s] > sp_max)
            sp_max = spec->sp_hi[s];
    }
    for (unsigned b = 0; b < 2; b++) {
        window(&spec->p2_lo[b], &spec->p2_hi[b], p2_ns[b], tick_hz);
        if (spec->p2_hi[b] > p2_max)
            p2_max = spec->p2_hi[b];
    }
    spec->span = sp_max + p2_max;
}

/* The first window holding value, or -1 (SyncSpec._find). */
static int find(const int64_t *lo, const int64_t *hi, unsigned count, int64_t value)
{
    for (unsigned i = 0; i < count; i++)
        if (lo[i] <= value && value <= hi[i])
            return (int)i;
    return -1;
}

int sync_find_p1(const struct sync_spec *spec, int64_t width)
{
    return find(spec->p1_lo, spec->p1_hi, 2, width);
}

int sync_classify(const struct sync_spec *spec, int64_t w1, int64_t gap, int64_t w2,
                  unsigned *axis, unsigned *station, unsigned *bit)
{
    int a = find(spec->p1_lo, spec->p1_hi, 2, w1);
    if (a < 0)  /* most pairs are two laser pulses: no need to look further */
        return 0;
    int s = find(spec->sp_lo, spec->sp_hi, 4, gap);
    int b = find(spec->p2_lo, spec->p2_hi, 2, w2);
    if (s < 0 || b < 0)
        return 0;
    *axis = (unsigned)a;
    *station = (unsigned)s;
    *bit = (unsigned)b;
    return 1;
}
