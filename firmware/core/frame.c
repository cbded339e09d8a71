/* Payload packers, header and CRC of protocol v1 frames, see frame.h. The layouts are the struct
 * formats of protocol/messages.py, little-endian, no padding. */
#include "frame.h"

#include "cobs.h"
#include "crc.h"

unsigned pack_sweep_head(uint8_t *p, unsigned axis, unsigned base_station, unsigned n, uint32_t sweep_index,
                         uint64_t sync_tick, uint32_t period_ticks)
{
    /* "<BBBBIQI": axis, base_station, n, flags (reserved, 0 in v1), index, sync tick, period */
    p[0] = (uint8_t)axis;
    p[1] = (uint8_t)base_station;
    p[2] = (uint8_t)n;
    p[3] = 0;
    put_u32(p + 4, sweep_index);
    put_u64(p + 8, sync_tick);
    put_u32(p + 16, period_ticks);
    return SWEEP_HEAD_BYTES;
}

unsigned pack_sweep_pulse(uint8_t *p, uint32_t rise, uint32_t fall, unsigned flags)
{
    put_u32(p, rise);
    put_u32(p + 4, fall);
    p[8] = (uint8_t)flags;
    return SWEEP_PULSE_BYTES;
}

unsigned pack_status(uint8_t *p, const struct msg_status *m)
{
    put_u32(p, m->edges_captured);
    put_u32(p + 4, m->captures_overwritten);
    put_u32(p + 8, m->syncs_decoded);
    put_u32(p + 12, m->syncs_rejected);
    put_u32(p + 16, m->uart_overruns);
    put_u32(p + 20, m->timer_wraps);
    put_u64(p + 24, m->uptime_ticks);
    return STATUS_BYTES;
}

unsigned pack_device_info(uint8_t *p, const struct msg_device_info *m)
{
    p[0] = m->major;
    p[1] = m->minor;
    p[2] = m->patch;
    p[3] = m->protocol_version;
    put_u32(p + 4, m->timer_clock_hz);
    put_u32(p + 8, m->prescaler);
    put_u32(p + 12, m->rotor_rate_mhz);
    put_u32(p + 16, m->uart_baud);
    p[20] = m->n;
    for (unsigned i = 0; i < m->n; i++)
        p[DEVICE_INFO_BYTES + i] = m->channels[i];
    return DEVICE_INFO_BYTES + m->n;
}

unsigned pack_token(uint8_t *p, uint32_t token)
{
    put_u32(p, token);
    return TOKEN_BYTES;
}

unsigned pack_ack(uint8_t *p, unsigned command_type, unsigned command_seq)
{
    p[0] = (uint8_t)command_type;
    put_u16(p + 1, command_seq);
    return ACK_BYTES;
}

unsigned pack_nack(uint8_t *p, unsigned command_type, unsigned command_seq, unsigned reason)
{
    p[0] = (uint8_t)command_type;
    put_u16(p + 1, command_seq);
    p[3] = (uint8_t)reason;
    return NACK_BYTES;
}

unsigned pack_base_station_info(uint8_t *p, const struct msg_base_station_info *m)
{
    /* "<BI8i": station, rotor rate, R1 offset xyz, R2 offset xyz, R1 tilt, R2 tilt */
    p[0] = m->base_station;
    put_u32(p + 1, m->rotor_rate_mhz);
    for (unsigned i = 0; i < 3; i++) {
        put_u32(p + 5 + 4 * i, (uint32_t)m->r1_offset_um[i]);
        put_u32(p + 17 + 4 * i, (uint32_t)m->r2_offset_um[i]);
    }
    put_u32(p + 29, (uint32_t)m->r1_tilt_urad);
    put_u32(p + 33, (uint32_t)m->r2_tilt_urad);
    return BASE_STATION_INFO_BYTES;
}

unsigned pack_sweep_start(uint8_t *p, unsigned axis, unsigned base_station, uint32_t sweep_index,
                          uint64_t sync_tick, uint32_t period_ticks)
{
    /* "<BBIQI": axis, base_station, index, sync tick, period */
    p[0] = (uint8_t)axis;
    p[1] = (uint8_t)base_station;
    put_u32(p + 2, sweep_index);
    put_u64(p + 6, sync_tick);
    put_u32(p + 14, period_ticks);
    return SWEEP_START_BYTES;
}

unsigned pack_crossing(uint8_t *p, unsigned sensor, unsigned axis, unsigned base_station, unsigned flags,
                       unsigned sweep_index, uint32_t rise, unsigned width)
{
    /* "<BBBHIH": sensor, axis | station << 1, flags, index (low 16 bits), rise, width */
    p[0] = (uint8_t)sensor;
    p[1] = (uint8_t)(axis | base_station << 1);
    p[2] = (uint8_t)flags;
    put_u16(p + 3, sweep_index & 0xFFFFu);
    put_u32(p + 5, rise);
    put_u16(p + 9, width);
    return CROSSING_BYTES;
}

unsigned frame_finish(uint8_t *body, unsigned type, unsigned seq, unsigned device, unsigned payload_len)
{
    /* "<BBHHH": version, type, seq (mod 2^16), device, payload length */
    body[0] = PROTOCOL_VERSION;
    body[1] = (uint8_t)type;
    put_u16(body + 2, seq & 0xFFFFu);
    put_u16(body + 4, device);
    put_u16(body + 6, payload_len);
    unsigned len = FRAME_HEADER_BYTES + payload_len;
    put_u32(body + len, crc32_iso_hdlc(body, len));
    return len + FRAME_CRC_BYTES;
}

unsigned frame_wire(uint8_t *out, const uint8_t *body, unsigned body_len)
{
    unsigned n = cobs_encode(out, body, body_len);
    out[n] = 0;
    return n + 1;
}

unsigned frame_wire_len(const uint8_t *body, unsigned body_len)
{
    return cobs_encoded_len(body, body_len) + 1;
}
