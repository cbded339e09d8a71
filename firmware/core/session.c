/* BoardSession.receive for the board, see session.h. The checks run in docs/protocol.md §4's order
 * (size, COBS, size, CRC, version, length, type, payload length, values); a board knows only the
 * command types, so any other type — unknown, or a board-to-host type whatever its payload — is
 * UNKNOWN_TYPE before its payload is looked at (nack_for's rule). */
#include "session.h"

#include "cobs.h"
#include "crc.h"
#include "frame.h"
#include "params.h"

static int refuse(struct session_command *cmd, unsigned type, unsigned seq, unsigned reason)
{
    cmd->type = (uint8_t)type;
    cmd->seq = (uint16_t)seq;
    cmd->nack_reason = (uint8_t)reason;
    return 0;
}

int session_receive(struct session_command *cmd, const uint8_t *raw, int n)
{
    uint8_t body[CMD_FRAME_MAX];
    *cmd = (struct session_command){0};
    /* 1: longer than any command a board holds; 2-4: nothing in it can be trusted */
    if (n < 0 || n > (int)CMD_FRAME_MAX)
        return refuse(cmd, 0, 0, NACK_BAD_FRAME);
    int len = cobs_decode(body, raw, (unsigned)n);
    if (len < (int)FRAME_MIN_BYTES || crc32_iso_hdlc(body, (unsigned)len) != CRC32_RESIDUE)
        return refuse(cmd, 0, 0, NACK_BAD_FRAME);
    unsigned type = body[1], seq = get_u16(body + 2);
    unsigned payload_len = (unsigned)len - FRAME_MIN_BYTES;
    const uint8_t *payload = body + FRAME_HEADER_BYTES;
    if (body[0] != PROTOCOL_VERSION)                      /* 5 */
        return refuse(cmd, type, seq, NACK_UNSUPPORTED_VERSION);
    if (get_u16(body + 6) != payload_len)                 /* 6 */
        return refuse(cmd, type, seq, NACK_BAD_LENGTH);
    unsigned want;                                        /* 7, then 8 */
    switch (type) {
    case MSG_PING:           want = TOKEN_BYTES; break;
    case MSG_GET_INFO:       want = 0; break;
    case MSG_RESET_COUNTERS: want = 0; break;
    case MSG_SET_STREAM:     want = SET_STREAM_BYTES; break;
    default:
        return refuse(cmd, type, seq, NACK_UNKNOWN_TYPE);
    }
    if (payload_len != want)
        return refuse(cmd, type, seq, NACK_BAD_LENGTH);
    cmd->type = (uint8_t)type;
    cmd->seq = (uint16_t)seq;
    if (type == MSG_PING) {
        cmd->token = get_u32(payload);
    } else if (type == MSG_SET_STREAM) {
        if (payload[0] > 3)                               /* 9: StreamMode.PER_PULSE is the last */
            return refuse(cmd, type, seq, NACK_BAD_VALUE);
        cmd->sweeps = payload[0];
        cmd->status_interval_ms = (uint16_t)get_u16(payload + 1);
    }
    return 1;
}
