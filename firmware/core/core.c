/* The firmware's state and main loop (firmware_model/firmware.py: __init__, the end of boot, main_next). */
#include "internal.h"

#define MERGE_US 100 /* the same sync on different sensors: references this close (see firmware.py) */

void core_init(struct fw *fw, const struct fw_params *p)
{
    /* every field has its value below; word by word (the struct is 8-aligned, a whole number of words)
     * because the core has no memset, and so four stations' state does not lengthen the boot */
    _Static_assert(sizeof(struct fw) % 4 == 0, "struct fw is a whole number of words");
    for (unsigned i = 0; i < sizeof *fw / 4; i++)
        ((volatile uint32_t *)fw)[i] = 0;
    fw->n = p->sensor_count;
    fw->device = p->device_id;
    fw->pr1 = p->prescaler + 1;
    fw->pclk_hz = p->pclk_hz;
    fw->prescaler = p->prescaler;
    fw->baud = p->baud;
    fw->rotor_rate_mhz = p->rotor_rate_mhz;
    fw->firmware_version = p->firmware_version;
    fw->lock_syncs = p->lock_syncs;
    fw->unlock_misses = p->unlock_misses;
    fw->forward_broadcast = p->forward_broadcast;
    fw->edge_cap = p->edge_buffer_entries < EDGE_RING_MAX ? p->edge_buffer_entries : EDGE_RING_MAX;
    fw->tx_cap = p->tx_buffer_bytes < TX_RING_MAX ? p->tx_buffer_bytes : TX_RING_MAX;
    fw->tick_hz = (int64_t)p->pclk_hz / fw->pr1;  /* nominal: the firmware's compile-time clock */
    fw->period_nominal = p->period_ticks;
    fw->tolerance = (int64_t)p->sync_tolerance_us * fw->tick_hz / 1000000;
    fw->merge = (int64_t)MERGE_US * fw->tick_hz / 1000000;
    core_sync_spec(&fw->spec, fw->tick_hz);
    pulses_init(fw);
    window_init(fw);
    lock_init(fw);
    fw->stream = p->stream;
    fw->status_ticks = (int64_t)p->status_interval_ms * fw->tick_hz / 1000;
}

void core_boot(struct fw *fw, const uint32_t offset[4])
{
    for (unsigned t = 0; t < 4; t++)
        fw->offset[t] = offset[t];
    if (fw->status_ticks) {
        fw->status_deadline = core_now(fw) + fw->status_ticks;
        hal_set_match(2, (uint32_t)fw->status_deadline);
    }
}

int core_has_work(const struct fw *fw)
{
    return fw->ring_pushed != fw->ring_popped || fw->window_due || fw->timeout_due || fw->status_due
           || fw->cmd_pushed != fw->cmd_popped;
}

unsigned core_main_pass(struct fw *fw, struct core_pass *pass)
{
    unsigned steps = 0;
    pass->count = pass->used = pass->lost = pass->lost_bytes = 0;
    if (!core_has_work(fw))
        return 0;  /* WFI */
    while (fw->ring_pushed != fw->ring_popped) {
        const struct core_edge *e = &fw->ring[fw->ring_head];
        int k = window_first(fw);
        if (k >= 0 && e->tick >= fw->win[k].end) {
            window_close(fw, (unsigned)k, pass);  /* the window ended before this edge */
        } else {
            struct core_edge edge = *e;
            if (++fw->ring_head == fw->edge_cap)
                fw->ring_head = 0;
            fw->ring_popped++;  /* the entry is copied: the handlers may reuse it */
            pulses_edge(fw, &edge, pass);
        }
        steps++;
    }
    if (fw->window_due) {
        fw->window_due = 0;
        window_ended(fw, pass);
        steps++;
    }
    if (fw->timeout_due) {
        fw->timeout_due = 0;
        lock_missed(fw);
        steps++;
    }
    if (fw->status_due) {
        fw->status_due = 0;
        int64_t now = core_now(fw);
        if (fw->status_ticks && now >= fw->status_deadline) {
            commands_status(fw, now, pass);
            fw->status_deadline += fw->status_ticks;
            hal_set_match(2, (uint32_t)fw->status_deadline);
        }
        steps++;
    }
    while (fw->cmd_pushed != fw->cmd_popped) {
        unsigned slot = fw->cmd_popped % CMD_QUEUE_MAX;
        commands_answer(fw, fw->cmd_queue[slot], fw->cmd_queue_len[slot], pass);
        fw->cmd_popped++;
        steps++;
    }
    return steps;
}

unsigned core_tx_seq(const struct fw *fw)
{
    return fw->seq;
}
