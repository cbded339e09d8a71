/* Pulse assembly (firmware_model/pulses.py): rise and fall captures of one sensor into pulses, and
 * pulses into sync pairs or laser-pulse candidates of the open sweep window. */
#include "internal.h"
#include "sync_spec.h"

void pulses_init(struct fw *fw)
{
    for (unsigned s = 0; s < CORE_MAX_SENSORS; s++) {
        fw->open_rise[s] = -1;
        fw->prev_rise[s] = -1;
        fw->prev_fall[s] = -1;
        fw->prev_flags[s] = 0;
    }
}

/* An edge that went missing inside an open window still marks its sensor's slot there. */
static void mark(struct fw *fw, unsigned s, int64_t tick, unsigned flag)
{
    for (unsigned k = 0; k < MAX_STATIONS; k++) {
        struct window *w = &fw->win[k];
        if (w->open && w->start <= tick && tick < w->end)
            w->slot_flags[s] |= (uint8_t)flag;
    }
}

int pulses_slot(struct window *w, unsigned s, int64_t rise, int64_t fall, unsigned flags)
{
    /* several pulses in one window (reflections): keep the widest complete one */
    if (!(w->open && w->start <= rise && rise < w->end))
        return 0;
    uint32_t rise_at = (uint32_t)(rise - w->sync);
    /* a pulse without its fall ranks below any complete one; a complete one is shorter than its window */
    int64_t width = fall >= 0 ? (int64_t)(uint32_t)(fall - rise) : -1;
    int first = w->slot_count[s] == 0;
    if (w->slot_count[s] < 2)
        w->slot_count[s]++;  /* saturates: only none, one and several are told apart */
    w->slot_flags[s] |= (uint8_t)flags;
    int64_t kept = (w->slot_flags[s] & SLOT_NO_FALL) ? -1 : (int64_t)(uint32_t)(w->slot_fall[s] - w->slot_rise[s]);
    if (first || width > kept) {
        w->slot_rise[s] = rise_at;
        if (fall >= 0) {
            w->slot_fall[s] = (uint32_t)(fall - w->sync);
            w->slot_flags[s] &= (uint8_t)~SLOT_NO_FALL;
        } else {
            w->slot_fall[s] = 0;
            w->slot_flags[s] |= (uint8_t)SLOT_NO_FALL;
        }
    }
    return 1;
}

/* A laser pulse for every open window it lies in (several stations' windows may overlap); per
 * pulse, a Crossing for each at once. */
void pulses_candidate(struct fw *fw, unsigned s, int64_t rise, int64_t fall, unsigned flags, struct core_pass *pass)
{
    for (unsigned k = 0; k < MAX_STATIONS; k++)
        if (pulses_slot(&fw->win[k], s, rise, fall, flags) && fw->stream == STREAM_PER_PULSE)
            window_crossing(fw, k, s, rise, fall, flags, pass);
}

/* A pulse is held back until the next one shows it was not a sync's P1 (or its window closes), so a
 * sync-shaped pair never lands in a sweep as a laser pulse. fall < 0: its fall was overwritten. */
static void pulse(struct fw *fw, unsigned s, int64_t rise, int64_t fall, unsigned flags, struct core_pass *pass)
{
    if (fall >= 0 && fw->prev_rise[s] >= 0) {
        unsigned axis, station, bit;
        int64_t w1 = fw->prev_fall[s] - fw->prev_rise[s];
        if (sync_classify(&fw->spec, w1, rise - fw->prev_rise[s], fall - rise, &axis, &station, &bit)) {
            /* the timing reference: P1's centre less half its nominal width, which the comparator's
             * threshold does not move (docs/architecture.md, "Timing reference") */
            int64_t ref = fw->prev_rise[s] + floor_div(w1 - fw->spec.p1_nominal[axis], 2);
            fw->prev_rise[s] = -1;
            lock_sync(fw, s, ref, axis, station, bit, pass);
            return;
        }
    }
    if (fw->prev_rise[s] >= 0)
        pulses_candidate(fw, s, fw->prev_rise[s], fw->prev_fall[s], fw->prev_flags[s], pass);
    if (fall >= 0 && !(fw->stream == STREAM_PER_PULSE && sync_find_p1(&fw->spec, fall - rise) < 0)) {
        fw->prev_rise[s] = rise;
        fw->prev_fall[s] = fall;
        fw->prev_flags[s] = (uint8_t)flags;
    } else {  /* without its fall, or (per pulse: sent now) too narrow or too wide for any P1, it is no P1 */
        fw->prev_rise[s] = -1;
        pulses_candidate(fw, s, rise, fall, flags, pass);
    }
}

void pulses_edge(struct fw *fw, const struct core_edge *e, struct core_pass *pass)
{
    unsigned s = e->sensor;
    int64_t tick = e->tick;
    if (e->level) {  /* rising */
        if (e->lost) {  /* the fall before it was overwritten: the open pulse ends unseen */
            if (fw->open_rise[s] >= 0)
                pulse(fw, s, fw->open_rise[s], -1, FLAG_OVERWRITTEN | e->soft, pass);
            else
                mark(fw, s, tick, FLAG_OVERWRITTEN);
        }
        fw->open_rise[s] = tick;
        return;
    }
    int64_t rise = fw->open_rise[s];
    fw->open_rise[s] = -1;
    if (e->lost || rise < 0) {  /* the rise was overwritten: a pulse of unknown start */
        if (e->lost)
            mark(fw, s, tick, FLAG_OVERWRITTEN);
        if (fw->prev_rise[s] >= 0) {  /* the pulse before it was no P1 of a sync */
            pulses_candidate(fw, s, fw->prev_rise[s], fw->prev_fall[s], fw->prev_flags[s], pass);
            fw->prev_rise[s] = -1;
        }
        return;
    }
    pulse(fw, s, rise, tick, e->soft, pass);
}
