/* A Sweep frame's pulses to the tracker's angles and times, for host/pipeline.py's steady path: the same
 * numbers its Python (HostPipeline._steady_sweep, measurement.sweep_angles_times with centre timing)
 * computes from the decoded SensorPulses, bit for bit, without building them.
 *
 * Contract: ``payload`` is a Sweep payload already checked by the decoder (protocol/framing.py: its
 * length is the 20-byte head plus 9 bytes per pulse, docs/protocol.md §3.2), ``n`` its pulse count.
 * Each pulse is rise u32, fall u32, flags u8, little-endian, read byte by byte (any host byte order).
 * A SEEN pulse with its falling edge has its centre 0.5 (rise + fall) ticks after the sync: angle
 * centre * scale (rad, scale = 2 pi / period ticks, the caller's double) and time (sync + centre) /
 * tick_hz (s); every other pulse gives NaN for both. The sums are exact (integers below 2^53) and each
 * rounding is one IEEE operation in the Python's order, so the doubles are the Python's.
 */
#include <math.h>
#include <stdint.h>

#include "sweep.h"

#define SWEEP_HEAD 20
#define PULSE_SIZE 9
#define FLAG_SEEN 0x01
#define FLAG_MULTIPLE 0x02
#define FLAG_NO_FALL 0x08

static uint32_t u32_at(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

int sweep_centre_angles(const char *payload, int n, uint64_t sync, double scale, double tick_hz, double *z,
                        double *times, int *counts, uint64_t *seen_mask)
{
    if (n < 0 || n > SWEEP_MAX_PULSES)
        return SWEEP_TOO_MANY;
    const unsigned char *p = (const unsigned char *)payload + SWEEP_HEAD;
    double sync_f = (double)sync;   /* Python's int + float: the int rounded to the nearest double first */
    int seen = 0, multiple = 0;
    uint64_t mask = 0;
    for (int i = 0; i < n; i++, p += PULSE_SIZE) {
        unsigned flags = p[8];
        z[i] = times[i] = NAN;
        if (!(flags & FLAG_SEEN))
            continue;
        seen++;
        mask |= (uint64_t)1 << i;
        if (flags & FLAG_MULTIPLE)
            multiple++;
        if (flags & FLAG_NO_FALL)
            continue;
        double centre = 0.5 * (double)((uint64_t)u32_at(p) + u32_at(p + 4));
        z[i] = centre * scale;
        times[i] = (sync_f + centre) / tick_hz;
    }
    counts[0] = seen;
    counts[1] = multiple;
    *seen_mask = mask;
    return SWEEP_OK;
}
