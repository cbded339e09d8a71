/* Status and commands (firmware_model/commands.py): the board's counters as a Status, and each
 * command frame answered through the board end of the protocol session (session.c). */
#include "internal.h"
#include "session.h"

int64_t commands_timer_wraps(const struct fw *fw, int64_t now)
{
    /* wraps of all four free-running timers since they started, from the extended time base */
    int64_t total = 0;
    for (unsigned t = 0; t < 4; t++) {
        unsigned bits = timer_bits(t);
        int64_t d = fw->offset[t];
        if (d >= (int64_t)1 << (bits - 1))  /* the start offset as a small signed number of ticks */
            d -= (int64_t)1 << bits;
        total += floor_shift(now + d, bits);
    }
    return total;
}

void commands_status(struct fw *fw, int64_t now, struct core_pass *pass)
{
    uint8_t body[FRAME_MIN_BYTES + STATUS_BYTES];
    struct msg_status m = {
        .edges_captured = fw->edges, .captures_overwritten = fw->overwritten, .syncs_decoded = fw->syncs_ok,
        .syncs_rejected = fw->syncs_rejected, .uart_overruns = fw->uart_overruns,
        .timer_wraps = (uint32_t)commands_timer_wraps(fw, now) - fw->wraps_base, .uptime_ticks = (uint64_t)now,
    };
    uint16_t seq = output_take_seq(fw);
    unsigned len = frame_finish(body, MSG_STATUS, seq, fw->device, pack_status(body + FRAME_HEADER_BYTES, &m));
    output_emit(pass, body, len, seq, MSG_STATUS, -1);
}

/* What GetInfo answers (Commands.device_info). */
static unsigned pack_info(const struct fw *fw, uint8_t *p)
{
    struct msg_device_info m = {
        .major = (uint8_t)(fw->firmware_version >> 16), .minor = (uint8_t)(fw->firmware_version >> 8),
        .patch = (uint8_t)fw->firmware_version, .protocol_version = PROTOCOL_VERSION,
        .timer_clock_hz = fw->pclk_hz, .prescaler = fw->prescaler, .rotor_rate_mhz = fw->rotor_rate_mhz,
        .uart_baud = fw->baud, .n = (uint8_t)fw->n,
    };
    /* protocol.Channel: the four CAP0 inputs, then GPIO + pin */
    for (unsigned s = 0; s < fw->n; s++)
        m.channels[s] = (uint8_t)(s < 4 ? s : 0x10u + (s - 4));
    return pack_device_info(p, &m);
}

void commands_answer(struct fw *fw, const uint8_t *raw, int n, struct core_pass *pass)
{
    struct session_command cmd;
    uint8_t body[FRAME_MIN_BYTES + DEVICE_INFO_BYTES + CORE_MAX_SENSORS];
    uint8_t *p = body + FRAME_HEADER_BYTES;
    unsigned type, payload_len;
    unsigned before = fw->stream;
    if (!session_receive(&cmd, raw, n)) {  /* a Nack is its own reply */
        type = MSG_NACK;
        payload_len = pack_nack(p, cmd.type, cmd.seq, cmd.nack_reason);
    } else {
        if (cmd.type == MSG_SET_STREAM) {
            fw->stream = cmd.sweeps;
            for (unsigned k = 0; k < MAX_STATIONS; k++)
                fw->win[k].held_len = 0;  /* every station's held azimuth frame, dropped unsent */
            fw->status_ticks = (int64_t)cmd.status_interval_ms * fw->tick_hz / 1000;
            if (fw->status_ticks) {
                fw->status_deadline = core_now(fw) + fw->status_ticks;
                hal_set_match(2, (uint32_t)fw->status_deadline);
            }
        } else if (cmd.type == MSG_RESET_COUNTERS) {
            fw->edges = fw->overwritten = fw->syncs_ok = fw->syncs_rejected = fw->uart_overruns = 0;
            fw->wraps_base = (uint32_t)commands_timer_wraps(fw, core_now(fw));
        }
        /* BoardSession.reply: GetInfo -> DeviceInfo, Ping -> Pong, SetStream and ResetCounters -> Ack */
        if (cmd.type == MSG_GET_INFO) {
            type = MSG_DEVICE_INFO;
            payload_len = pack_info(fw, p);
        } else if (cmd.type == MSG_PING) {
            type = MSG_PONG;
            payload_len = pack_token(p, cmd.token);
        } else {
            type = MSG_ACK;
            payload_len = pack_ack(p, cmd.type, cmd.seq);
        }
    }
    uint16_t seq = output_take_seq(fw);
    output_emit(pass, body, frame_finish(body, type, seq, fw->device, payload_len), seq, type, -1);
    if (fw->stream == STREAM_PER_PULSE && before != STREAM_PER_PULSE)
        window_announce_open(fw, pass);  /* the windows already open get their SweepStart after the Ack */
}
