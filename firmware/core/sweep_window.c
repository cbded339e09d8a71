/* Sweep windows, one per base station (firmware_model/sweep_window.py): from the end of a station's
 * sync pair to where its rotor reaches the other axis' zero, the best pulse per sensor, and the Sweep
 * frame when the window closes. Several stations' windows may be open at once. */
#include "internal.h"

_Static_assert(CORE_SWEEP_FRAME_MAX >= FRAME_BODY_MAX, "the held azimuth frame is a whole Sweep body");

void window_init(struct fw *fw)
{
    for (unsigned k = 0; k < MAX_STATIONS; k++) {
        struct window *w = &fw->win[k];
        w->open = 0;
        w->axis = 0;
        w->sync = w->start = w->end = 0;
        w->index = 0;
        w->period = 0;
        for (unsigned s = 0; s < CORE_MAX_SENSORS; s++) {
            w->sync_rise[s] = SYNC_RISE_NONE;
            w->slot_rise[s] = w->slot_fall[s] = 0;
            w->slot_count[s] = 0;
            w->slot_flags[s] = 0;
        }
        w->held_len = 0;
    }
}

int window_first(const struct fw *fw)
{
    int best = -1;
    for (unsigned k = 0; k < MAX_STATIONS; k++)
        if (fw->win[k].open && (best < 0 || fw->win[k].end < fw->win[best].end))
            best = (int)k;
    return best;
}

static unsigned open_count(const struct fw *fw)
{
    unsigned n = 0;
    for (unsigned k = 0; k < MAX_STATIONS; k++)
        n += fw->win[k].open;
    return n;
}

/* MR1 at the earliest open window end; check: one already past is due now. */
static void arm_window(struct fw *fw, int check)
{
    int k = window_first(fw);
    if (k < 0)
        return;
    int64_t end = fw->win[k].end;
    hal_set_match(1, (uint32_t)end);
    if (check && end <= core_now(fw))
        fw->window_due = 1;
}

/* The SweepStart of station's window (per pulse). */
static __attribute__((noinline)) void send_sweep_start(struct fw *fw, unsigned station, struct core_pass *pass)
{
    uint8_t body[FRAME_MIN_BYTES + SWEEP_START_BYTES];
    const struct window *w = &fw->win[station];
    unsigned payload = pack_sweep_start(body + FRAME_HEADER_BYTES, w->axis, station, w->index, (uint64_t)w->sync,
                                        w->period);
    uint16_t seq = output_take_seq(fw);
    output_emit(pass, body, frame_finish(body, MSG_SWEEP_START, seq, fw->device, payload), seq, MSG_SWEEP_START, -1);
}

__attribute__((noinline)) void window_crossing(struct fw *fw, unsigned station, unsigned s, int64_t rise, int64_t fall, unsigned flags,
                     struct core_pass *pass)
{
    uint8_t body[FRAME_MIN_BYTES + CROSSING_BYTES];
    const struct window *w = &fw->win[station];
    /* from this sensor's own capture of the sync, or the sync's if it missed it (as window_close) */
    uint32_t ref = w->sync_rise[s] != SYNC_RISE_NONE ? (uint32_t)(int32_t)w->sync_rise[s] : 0;
    unsigned width = 0;
    flags |= FLAG_SEEN | (s >= 4 ? FLAG_SOFTWARE : 0) | (w->slot_count[s] > 1 ? FLAG_MULTIPLE : 0);
    if (fall >= 0)
        width = fall - rise < CROSSING_WIDTH_MAX ? (unsigned)(fall - rise) : CROSSING_WIDTH_MAX;
    else
        flags |= FLAG_NO_FALL;
    unsigned payload = pack_crossing(body + FRAME_HEADER_BYTES, s, w->axis, station, flags, w->index,
                                     (uint32_t)(rise - w->sync) - ref, width);
    uint16_t seq = output_take_seq(fw);
    /* the frame trace's event tick: the edge that completed the pulse (its fall; without one, its rise) */
    output_emit(pass, body, frame_finish(body, MSG_CROSSING, seq, fw->device, payload), seq, MSG_CROSSING,
                fall >= 0 ? fall : rise);
}

void window_announce_open(struct fw *fw, struct core_pass *pass)
{
    for (unsigned k = 0; k < MAX_STATIONS; k++)
        if (fw->win[k].open)
            send_sweep_start(fw, k, pass);
}

void window_open(struct fw *fw, unsigned station, unsigned s, unsigned axis, int64_t t, struct core_pass *pass)
{
    const struct station_lock *st = &fw->st[station];
    struct window *w = &fw->win[station];
    w->open = 1;
    w->axis = (uint8_t)axis;
    w->sync = t;
    w->index = st->index;
    w->period = (uint32_t)st->period[axis];
    w->start = t + fw->spec.span;
    /* where the rotor reaches the other axis' zero: an azimuth window at the station's next elevation
     * sync (c periods after its last), an elevation window one period after this revolution's azimuth */
    unsigned e = 1 - axis;
    int64_t periods = axis == 0 ? (int64_t)st->cycle : 1;
    w->end = st->pred_time[e] + periods * st->period[e] - fw->tolerance;
    if (w->end <= w->start)  /* no estimate of the other axis yet: half a nominal period */
        w->end = t + fw->period_nominal / 2 - fw->tolerance;
    for (unsigned i = 0; i < fw->n; i++) {
        w->sync_rise[i] = SYNC_RISE_NONE;
        w->slot_count[i] = 0;
        w->slot_flags[i] = 0;
    }
    w->sync_rise[s] = 0;
    fw->window_due = 0;
    arm_window(fw, open_count(fw) > 1);
    if (fw->stream == STREAM_PER_PULSE)
        send_sweep_start(fw, station, pass);
}

void window_ended(struct fw *fw, struct core_pass *pass)
{
    unsigned count = open_count(fw);
    if (count == 1) {  /* MR1 was armed for it */
        window_close(fw, (unsigned)window_first(fw), pass);
        return;
    }
    if (count == 0)
        return;
    int64_t now = core_now(fw);
    int k;
    while ((k = window_first(fw)) >= 0 && fw->win[k].end <= now)
        window_close(fw, (unsigned)k, pass);
}

/* The closed window's Sweep (per sweep, per revolution). Its own function, so the Sweep's body is on
 * the stack only here, not under the Crossings window_close sends. */
static __attribute__((noinline)) void send_sweep(struct fw *fw, unsigned station, struct core_pass *pass)
{
    uint8_t body[FRAME_BODY_MAX];
    struct window *w = &fw->win[station];
    unsigned n = fw->n;
    uint8_t *p = body + FRAME_HEADER_BYTES;
    p += pack_sweep_head(p, w->axis, station, n, w->index, (uint64_t)w->sync, w->period);
    for (unsigned s = 0; s < n; s++) {
        /* times from this sensor's own capture of the sync, or the sync's if it missed it */
        uint32_t ref = w->sync_rise[s] != SYNC_RISE_NONE ? (uint32_t)(int32_t)w->sync_rise[s] : 0;
        unsigned soft = s >= 4 ? FLAG_SOFTWARE : 0;
        unsigned kept = w->slot_flags[s] & ~SLOT_NO_FALL;
        if (w->slot_count[s] == 0) {
            p += pack_sweep_pulse(p, 0, 0, kept | soft);
            continue;
        }
        unsigned flags = FLAG_SEEN | soft | kept | (w->slot_count[s] > 1 ? FLAG_MULTIPLE : 0);
        uint32_t fall = 0;
        if (!(w->slot_flags[s] & SLOT_NO_FALL))
            fall = w->slot_fall[s] - ref;
        else
            flags |= FLAG_NO_FALL;
        p += pack_sweep_pulse(p, w->slot_rise[s] - ref, fall, flags);
    }
    unsigned payload = (unsigned)(p - body) - FRAME_HEADER_BYTES;
    if (fw->stream == STREAM_PER_REVOLUTION && w->axis == 0) {
        /* the azimuth frame waits for the elevation one, unnumbered: a frame takes its seq when it is
         * sent, so one dropped unsent (its elevation sync missed, a SetStream meanwhile) leaves no gap */
        for (unsigned i = 0; i < FRAME_HEADER_BYTES + payload; i++)
            w->held[i] = body[i];
        w->held_len = payload + 1;  /* 0 = none */
        w->held_end = w->end;
        return;
    }
    if (w->held_len) {  /* per revolution: the held azimuth frame first */
        uint16_t held_seq = output_take_seq(fw);
        unsigned held_len = frame_finish(w->held, MSG_SWEEP, held_seq, fw->device, w->held_len - 1);
        output_emit(pass, w->held, held_len, held_seq, MSG_SWEEP, w->held_end);
        w->held_len = 0;
    }
    uint16_t seq = output_take_seq(fw);
    unsigned len = frame_finish(body, MSG_SWEEP, seq, fw->device, payload);
    output_emit(pass, body, len, seq, MSG_SWEEP, w->end);
}

void window_close(struct fw *fw, unsigned station, struct core_pass *pass)
{
    struct window *w = &fw->win[station];
    int per_pulse = fw->stream == STREAM_PER_PULSE;
    for (unsigned s = 0; s < fw->n; s++)  /* the last pulse of each sensor, if it lies in this window */
        if (fw->prev_rise[s] >= 0 && pulses_slot(w, s, fw->prev_rise[s], fw->prev_fall[s], fw->prev_flags[s])
            && per_pulse)
            window_crossing(fw, station, s, fw->prev_rise[s], fw->prev_fall[s], fw->prev_flags[s], pass);
    w->open = 0;
    if (window_first(fw) >= 0) {  /* MR1 was armed for this one (or an earlier end): the next one's now */
        fw->window_due = 0;
        arm_window(fw, 1);
    }
    if (fw->stream == STREAM_OFF || per_pulse)
        return;  /* nothing is built: the frame would take a seq; per pulse, SweepStart and Crossings were sent */
    send_sweep(fw, station, pass);
}
