/* Sync lock, one per base station (firmware_model/sync_lock.py): decoded sync pairs against each
 * station's expected sequence of azimuth and elevation syncs, its cycle (time division), its measured
 * periods, missed syncs coasted over, its sweep index, and each sync's data bit into its broadcast
 * receiver. */
#include "broadcast_rx.h"
#include "internal.h"

#define ACQUIRE_TOLERANCE_PCT 5  /* while unlocked, sync spacing may be off its nominal value by this much */

void lock_init(struct fw *fw)
{
    for (unsigned k = 0; k < MAX_STATIONS; k++) {
        struct station_lock *st = &fw->st[k];
        st->ev_time = -1;
        st->locked = 0;
        st->good = 0;
        st->misses = 0;
        st->cand_time = -1;
        st->cand_axis = -1;
        st->cycle = 0;
        for (unsigned a = 0; a < 2; a++) {
            st->true_time[a] = -1;
            st->revs_since[a] = 0;
            st->pred_time[a] = -1;
            st->period[a] = 0;
        }
        st->expect_axis = 0;
        st->late = 0;
        st->index = 0;
        st->index_axis = -1;
        broadcast_reset(&st->receiver);
    }
}

/* cycle_of: the cycle (1..MAX_CYCLE) an elevation -> azimuth spacing shows, 0 when none. */
static unsigned cycle_of(int64_t gap, int64_t half)
{
    for (unsigned c = 1; c <= MAX_CYCLE; c++) {
        int64_t nominal = (int64_t)(2 * c - 1) * half;
        if (abs64(gap - nominal) * 100 <= nominal * ACQUIRE_TOLERANCE_PCT)
            return c;
    }
    return 0;
}

/* The next window's sweep_index: the next number whose parity is the axis (never repeats). */
static void next_index(struct station_lock *st, unsigned axis)
{
    if (st->index_axis < 0)
        st->index = axis;
    else
        st->index += axis != (unsigned)st->index_axis ? 1u : 2u;  /* u32: wraps as & U32 does */
    st->index_axis = (int32_t)axis;
}

static unsigned locked_count(const struct fw *fw)
{
    unsigned n = 0;
    for (unsigned k = 0; k < MAX_STATIONS; k++)
        n += fw->st[k].locked;
    return n;
}

/* The locked station whose expected sync is due first (lowest id on a tie), or -1. */
static int first_late(const struct fw *fw)
{
    int best = -1;
    for (unsigned k = 0; k < MAX_STATIONS; k++)
        if (fw->st[k].locked && (best < 0 || fw->st[k].late < fw->st[best].late))
            best = (int)k;
    return best;
}

/* MR3 at the earliest sync timeout over the locked stations; check: one already past is due now. */
static void arm_timeout(struct fw *fw, int check)
{
    int k = first_late(fw);
    if (k < 0)
        return;
    int64_t late = fw->st[k].late;
    hal_set_match(3, (uint32_t)late);
    if (check && late <= core_now(fw))
        fw->timeout_due = 1;
}

/* Expect the other axis' sync next, c periods after the last of that axis. */
static void arm_next(struct fw *fw, unsigned k, unsigned axis)
{
    struct station_lock *st = &fw->st[k];
    unsigned e = 1 - axis;
    st->expect_axis = e;
    st->late = st->pred_time[e] + (int64_t)st->cycle * st->period[e] + 2 * fw->tolerance + fw->spec.span;
    fw->timeout_due = 0;
    arm_timeout(fw, locked_count(fw) > 1);
}

static void unlock(struct fw *fw, unsigned k)
{
    struct station_lock *st = &fw->st[k];
    st->locked = 0;
    st->good = 0;
    st->cand_time = -1;
    st->cycle = 0;
    arm_timeout(fw, 1);  /* the other locked stations' timeouts */
}

/* Whether a sync of a station locked with cycle c > 1 lies m < c periods after its last of that axis. */
static int too_early(const struct fw *fw, const struct station_lock *st, unsigned axis, int64_t t)
{
    for (unsigned m = 1; m < st->cycle; m++)
        if (abs64(t - st->pred_time[axis] - (int64_t)m * st->period[axis]) <= fw->tolerance)
            return 1;
    return 0;
}

static void accept(struct fw *fw, unsigned k, unsigned axis, int64_t t)
{
    struct station_lock *st = &fw->st[k];
    int64_t revs = (int64_t)st->revs_since[axis] + 1;
    st->period[axis] = floor_div(t - st->true_time[axis], (int64_t)st->cycle * revs);
    st->true_time[axis] = st->pred_time[axis] = t;
    st->revs_since[axis] = 0;
    st->misses = 0;
    fw->syncs_ok++;
    next_index(st, axis);
    arm_next(fw, k, axis);
}

/* The sync's data bit into its station's receiver; a complete, intact record goes to the host. */
static void data_bit(struct fw *fw, unsigned station, unsigned bit, struct core_pass *pass)
{
    struct msg_base_station_info info;
    struct broadcast_rx *rx = &fw->st[station].receiver;
    if (!broadcast_push(rx, bit) || !fw->forward_broadcast)
        return;
    /* the record of the station whose syncs carried it, if its version and CRC-8 are right */
    if (broadcast_decode(&info, rx->buf) && info.base_station == station) {
        uint8_t body[FRAME_MIN_BYTES + BASE_STATION_INFO_BYTES];
        uint16_t seq = output_take_seq(fw);
        unsigned len = frame_finish(body, MSG_BASE_STATION_INFO, seq, fw->device,
                                    pack_base_station_info(body + FRAME_HEADER_BYTES, &info));
        output_emit(pass, body, len, seq, MSG_BASE_STATION_INFO, -1);
    }
}

void lock_sync(struct fw *fw, unsigned s, int64_t t, unsigned axis, unsigned station, unsigned bit,
               struct core_pass *pass)
{
    struct station_lock *st = &fw->st[station];
    struct window *w = &fw->win[station];
    if (st->ev_time >= 0 && abs64(t - st->ev_time) <= fw->merge) {
        if (w->open && w->sync == st->ev_time)
            w->sync_rise[s] = (int16_t)(t - w->sync);  /* the same sync, seen by another sensor */
        return;
    }
    st->ev_time = t;
    if (st->locked && too_early(fw, st, axis, t))
        unlock(fw, station);  /* seen more often than its cycle says: learn the cycle again */
    if (st->locked) {
        unsigned e = st->expect_axis;
        int64_t predicted = st->pred_time[e] + (int64_t)st->cycle * st->period[e];
        if (axis != e || abs64(t - predicted) > fw->tolerance) {
            fw->syncs_rejected++;
            return;
        }
        accept(fw, station, axis, t);
    } else {
        int64_t half = fw->period_nominal / 2;
        int consistent = 0;
        unsigned cycle = st->cycle;
        if (st->cand_time >= 0 && (int32_t)axis != st->cand_axis) {
            int64_t gap = t - st->cand_time;
            if (axis == 1) {  /* azimuth -> elevation: half a revolution, whatever the cycle */
                consistent = abs64(gap - half) * 100 <= half * ACQUIRE_TOLERANCE_PCT;
            } else {  /* elevation -> azimuth: (c - 1/2) revolutions, and the same c all along */
                cycle = cycle_of(gap, half);
                consistent = cycle > 0 && (st->cycle == 0 || st->cycle == cycle);
            }
        }
        if (consistent) {
            st->good++;
            st->cycle = cycle;
        } else {
            if (st->good > 1)
                fw->syncs_rejected++;
            st->good = 1;
            st->cycle = 0;
            broadcast_reset(&st->receiver);  /* not the sync after the last one: the bits in between are lost */
        }
        st->cand_time = t;
        st->cand_axis = (int32_t)axis;
        if (st->true_time[axis] >= 0 && consistent) {
            int64_t c = st->cycle ? st->cycle : 1;
            int64_t gap = t - st->true_time[axis];
            if (abs64(gap - c * fw->period_nominal) * 100 <= c * fw->period_nominal * ACQUIRE_TOLERANCE_PCT)
                st->period[axis] = floor_div(gap, c);
        }
        st->true_time[axis] = st->pred_time[axis] = t;
        st->revs_since[axis] = 0;
        if (st->good < fw->lock_syncs) {
            fw->syncs_ok++;
            data_bit(fw, station, bit, pass);
            return;
        }
        st->locked = 1;
        st->misses = 0;
        if (st->cycle == 0)  /* locked before any elevation -> azimuth spacing (lock_syncs < 3) */
            st->cycle = 1;
        next_index(st, axis);
        for (unsigned a = 0; a < 2; a++)
            if (st->period[a] == 0)
                st->period[a] = st->period[1 - a] ? st->period[1 - a] : fw->period_nominal;
        fw->syncs_ok++;
        arm_next(fw, station, axis);
    }
    if (w->open)  /* the station's previous window is over when its next sync comes */
        window_close(fw, station, pass);
    window_open(fw, station, s, axis, t, pass);
    data_bit(fw, station, bit, pass);
}

static void miss(struct fw *fw, unsigned k)
{
    struct station_lock *st = &fw->st[k];
    unsigned e = st->expect_axis;
    st->misses++;
    broadcast_reset(&st->receiver);
    st->pred_time[e] += (int64_t)st->cycle * st->period[e];  /* coast on the predicted time */
    st->revs_since[e]++;
    next_index(st, e);  /* the missed window still takes its index */
    if (st->misses >= fw->unlock_misses) {
        unlock(fw, k);
        return;
    }
    arm_next(fw, k, e);
}

void lock_missed(struct fw *fw)
{
    unsigned count = locked_count(fw);
    if (count == 0)
        return;
    if (count == 1) {  /* MR3 was armed for its sync */
        miss(fw, (unsigned)first_late(fw));
        return;
    }
    int64_t now = core_now(fw);
    int k;
    while ((k = first_late(fw)) >= 0 && fw->st[k].late <= now)
        miss(fw, (unsigned)k);
}
