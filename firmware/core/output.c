/* The board's outgoing bytes: frames numbered and collected during a main-loop pass, then moved into
 * the TX ring the UART handler drains 16 bytes at a time (Firmware._frame, _queue_frames, _send_fifo). */
#include "internal.h"

uint16_t output_take_seq(struct fw *fw)
{
    return fw->seq++;  /* u16: wraps as BoardSession's & 0xFFFF */
}

/* A frame's bytes into the pass, or counted as lost when the pass has no room (see core_pass). */
static uint8_t *pass_room(struct core_pass *pass, unsigned len, uint16_t seq, unsigned type, int64_t window_end)
{
    if (pass->count == PASS_FRAMES_MAX || PASS_BYTES_MAX - pass->used < len) {
        pass->lost++;
        pass->lost_bytes += len;
        return 0;
    }
    struct core_frame *f = &pass->frame[pass->count++];
    f->window_end = window_end;
    f->offset_type = pass->used | (uint32_t)type << 24;
    f->len = (uint16_t)len;
    f->seq = seq;
    pass->used += len;
    return pass->buf + CORE_FRAME_OFFSET(f);
}

void output_emit(struct core_pass *pass, const uint8_t *body, unsigned body_len, uint16_t seq, unsigned type,
                 int64_t window_end)
{
    uint8_t *out = pass_room(pass, frame_wire_len(body, body_len), seq, type, window_end);
    if (out)
        frame_wire(out, body, body_len);
}

void output_send_fifo(struct fw *fw)
{
    uint8_t chunk[UART_FIFO_BYTES];
    unsigned n = fw->tx_len < UART_FIFO_BYTES ? fw->tx_len : UART_FIFO_BYTES;
    unsigned head = fw->tx_head;
    for (unsigned i = 0; i < n; i++) {
        chunk[i] = fw->tx_buf[head];
        if (++head == TX_RING_MAX)
            head = 0;
    }
    fw->tx_head = head;
    fw->tx_len -= n;
    hal_uart_send(chunk, n);
    fw->tx_running = 1;
}

int core_queue_frame(struct fw *fw, const struct core_pass *pass, unsigned i)
{
    const struct core_frame *f = &pass->frame[i];
    if (fw->tx_len + f->len > fw->tx_cap) {
        fw->uart_overruns++;  /* the line drains slower than we produce: drop the whole frame */
        return 0;
    }
    unsigned tail = fw->tx_head + fw->tx_len;
    if (tail >= TX_RING_MAX)
        tail -= TX_RING_MAX;
    const uint8_t *src = pass->buf + CORE_FRAME_OFFSET(f);
    for (unsigned k = 0; k < f->len; k++) {
        fw->tx_buf[tail] = src[k];
        if (++tail == TX_RING_MAX)
            tail = 0;
    }
    fw->tx_len += f->len;
    fw->tx_queued += f->len;
    return 1;
}

void core_queue_done(struct fw *fw, const struct core_pass *pass)
{
    fw->uart_overruns += pass->lost;  /* frames the pass could not hold: dropped as the ring drops them */
    if (fw->tx_len && !fw->tx_running)
        output_send_fifo(fw);
}

void core_queue_frames(struct fw *fw, const struct core_pass *pass)
{
    for (unsigned i = 0; i < pass->count; i++)
        core_queue_frame(fw, pass, i);
    core_queue_done(fw, pass);
}
