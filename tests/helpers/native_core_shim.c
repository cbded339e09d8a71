/* The test HAL of the firmware core: each hal_* call goes to the Python chip of the board whose core
 * is running, through callbacks the harness (native_core.py) installs; the shim_* entry points name
 * that board. It lives with the tests, not in firmware/, because no chip ever runs it. */
#include <stddef.h>

#include "core.h"
#include "frame.h"
#include "session.h"
#include "broadcast_rx.h"

struct shim_hal {
    void     (*set_match)(unsigned k, uint32_t value);
    uint32_t (*tc0)(void);
    uint32_t (*ir0)(void);
    void     (*uart_send)(const uint8_t *data, unsigned n);
};

struct shim {
    struct shim_hal hal;
    struct fw fw;
    struct core_pass pass;
};

static struct shim *current;  /* the board whose core runs now: the core is not re-entrant per board */

void hal_set_match(unsigned k, uint32_t value) { current->hal.set_match(k, value); }
uint32_t hal_tc0(void) { return current->hal.tc0(); }
uint32_t hal_ir0(void) { return current->hal.ir0(); }
void hal_uart_send(const uint8_t *data, unsigned n) { current->hal.uart_send(data, n); }

/* Layout facts the harness checks its ctypes mirrors against. */
const uint32_t shim_layout[] = {
    sizeof(struct shim), offsetof(struct shim, fw), offsetof(struct shim, pass), sizeof(struct core_frame),
    offsetof(struct core_pass, frame), PASS_FRAMES_MAX, offsetof(struct fw, tx_queued),
    offsetof(struct core_pass, count), offsetof(struct core_pass, lost), offsetof(struct core_pass, lost_bytes),
};

void shim_init(struct shim *sh, const struct fw_params *p) { current = sh; core_init(&sh->fw, p); }
void shim_boot(struct shim *sh, const uint32_t offset[4]) { current = sh; core_boot(&sh->fw, offset); }

void shim_timer_irq(struct shim *sh, unsigned t, uint32_t ir, uint32_t cr0, unsigned pin, uint32_t tc0, uint32_t ir0)
{
    current = sh;
    core_timer_irq(&sh->fw, t, ir, cr0, pin, tc0, ir0);
}

void shim_gpio_irq(struct shim *sh, uint32_t mis, uint32_t levels, uint32_t tc0, uint32_t ir0)
{
    current = sh;
    core_gpio_irq(&sh->fw, mis, levels, tc0, ir0);
}

void shim_uart_irq(struct shim *sh, const uint8_t *rx, unsigned n, int thre, int overrun)
{
    current = sh;
    core_uart_irq(&sh->fw, rx, n, thre, overrun);
}

unsigned shim_main_pass(struct shim *sh) { current = sh; return core_main_pass(&sh->fw, &sh->pass); }
void shim_queue_frames(struct shim *sh) { current = sh; core_queue_frames(&sh->fw, &sh->pass); }
int shim_queue_frame(struct shim *sh, unsigned i) { current = sh; return core_queue_frame(&sh->fw, &sh->pass, i); }
void shim_queue_done(struct shim *sh) { current = sh; core_queue_done(&sh->fw, &sh->pass); }

/* The state the tests compare with the Python firmware's attributes: the board's, then each station's
 * (locked, misses, sweep index, azimuth period, cycle). The first 16 name station 0's as the board's. */
#define SHIM_STATE_WORDS (16u + 5u * MAX_STATIONS)
void shim_state(const struct shim *sh, int64_t out[SHIM_STATE_WORDS])
{
    const struct fw *fw = &sh->fw;
    const struct station_lock *st0 = &fw->st[0];
    int64_t v[16] = {fw->edges, fw->overwritten, fw->syncs_ok, fw->syncs_rejected, fw->uart_overruns,
                     fw->master_high, st0->locked, st0->misses, st0->index, fw->stream, fw->seq,
                     (int64_t)(fw->ring_pushed - fw->ring_popped), (int64_t)(fw->cmd_pushed - fw->cmd_popped),
                     fw->tx_len, fw->tx_running, st0->period[0]};
    for (unsigned i = 0; i < 16; i++)
        out[i] = v[i];
    for (unsigned k = 0; k < MAX_STATIONS; k++) {
        const struct station_lock *st = &fw->st[k];
        int64_t *o = out + 16 + 5 * k;
        o[0] = st->locked;
        o[1] = st->misses;
        o[2] = st->index;
        o[3] = st->period[0];
        o[4] = st->cycle;
    }
}

/* The sweep index of station 0's next window, for the tests of its u32 wrap (sync_lock.c's index). */
void shim_set_index(struct shim *sh, uint32_t index) { sh->fw.st[0].index = index; }

/* A complete wire frame for one payload: frame_finish, then COBS and the delimiter. */
unsigned shim_frame(uint8_t *out, unsigned type, unsigned seq, unsigned device, const uint8_t *payload, unsigned len)
{
    uint8_t body[FRAME_MIN_BYTES + 1024];
    for (unsigned i = 0; i < len; i++)
        body[FRAME_HEADER_BYTES + i] = payload[i];
    return frame_wire(out, body, frame_finish(body, type, seq, device, len));
}
