/* Protocol v1 frames as the board sends them (protocol/messages.py, protocol/framing.py): payload
 * layouts, the 8-byte header, the CRC-32 and COBS. A frame is built in a body buffer: the payload is
 * packed at body + FRAME_HEADER_BYTES, frame_finish puts the header in front and the CRC behind, and
 * cobs_encode plus one 0x00 delimiter make the bytes on the wire. */
#ifndef DUALSWEEP_FRAME_H
#define DUALSWEEP_FRAME_H

#include <stdint.h>

#define PROTOCOL_VERSION    1u
#define FRAME_HEADER_BYTES  8u
#define FRAME_CRC_BYTES     4u
#define FRAME_MIN_BYTES     (FRAME_HEADER_BYTES + FRAME_CRC_BYTES)
#define COMMAND_FLAG        0x80u

/* protocol.MessageType */
enum msg_type {
    MSG_DEVICE_INFO = 0x01, MSG_SWEEP = 0x02, MSG_STATUS = 0x03, MSG_PONG = 0x04, MSG_ACK = 0x05,
    MSG_NACK = 0x06, MSG_BASE_STATION_INFO = 0x07, MSG_SWEEP_START = 0x08, MSG_CROSSING = 0x09,
    MSG_PING = 0x81, MSG_GET_INFO = 0x82, MSG_SET_STREAM = 0x83, MSG_RESET_COUNTERS = 0x84,
};

/* protocol.NackReason */
enum nack_reason {
    NACK_BAD_FRAME = 1, NACK_UNKNOWN_TYPE = 2, NACK_BAD_LENGTH = 3, NACK_BAD_VALUE = 4,
    NACK_UNSUPPORTED_VERSION = 5,
};

/* Payload sizes (docs/protocol.md §3) */
#define SWEEP_HEAD_BYTES     20u
#define SWEEP_PULSE_BYTES    9u
#define STATUS_BYTES         32u
#define DEVICE_INFO_BYTES    21u   /* + one channel byte per sensor */
#define TOKEN_BYTES          4u
#define ACK_BYTES            3u
#define NACK_BYTES           4u
#define SET_STREAM_BYTES     3u
#define BASE_STATION_INFO_BYTES 37u
#define SWEEP_START_BYTES    18u   /* v1.2 */
#define CROSSING_BYTES       11u   /* v1.2 */
#define CROSSING_WIDTH_MAX   0xFFFFu
/* The longest body the board sends: a Sweep of 16 sensors. */
#define FRAME_BODY_MAX (FRAME_MIN_BYTES + SWEEP_HEAD_BYTES + 16u * SWEEP_PULSE_BYTES)

struct msg_status {
    uint32_t edges_captured, captures_overwritten, syncs_decoded, syncs_rejected, uart_overruns, timer_wraps;
    uint64_t uptime_ticks;
};

struct msg_device_info {
    uint8_t  major, minor, patch, protocol_version;
    uint32_t timer_clock_hz, prescaler, rotor_rate_mhz, uart_baud;
    uint8_t  n;
    uint8_t  channels[16];
};

struct msg_base_station_info {
    uint8_t  base_station;
    uint32_t rotor_rate_mhz;
    int32_t  r1_offset_um[3], r2_offset_um[3];
    int32_t  r1_tilt_urad, r2_tilt_urad;
};

/* Each packer writes one payload (or its part) at p and returns the bytes written. */
unsigned pack_sweep_head(uint8_t *p, unsigned axis, unsigned base_station, unsigned n, uint32_t sweep_index,
                         uint64_t sync_tick, uint32_t period_ticks);
unsigned pack_sweep_pulse(uint8_t *p, uint32_t rise, uint32_t fall, unsigned flags);
unsigned pack_status(uint8_t *p, const struct msg_status *m);
unsigned pack_device_info(uint8_t *p, const struct msg_device_info *m);
unsigned pack_token(uint8_t *p, uint32_t token);
unsigned pack_ack(uint8_t *p, unsigned command_type, unsigned command_seq);
unsigned pack_nack(uint8_t *p, unsigned command_type, unsigned command_seq, unsigned reason);
unsigned pack_base_station_info(uint8_t *p, const struct msg_base_station_info *m);
unsigned pack_sweep_start(uint8_t *p, unsigned axis, unsigned base_station, uint32_t sweep_index,
                          uint64_t sync_tick, uint32_t period_ticks);
unsigned pack_crossing(uint8_t *p, unsigned sensor, unsigned axis, unsigned base_station, unsigned flags,
                       unsigned sweep_index, uint32_t rise, unsigned width);

/* The header in body[0..8) and the CRC-32 after the payload_len payload bytes; returns the body length. */
unsigned frame_finish(uint8_t *body, unsigned type, unsigned seq, unsigned device, unsigned payload_len);
/* The complete wire frame of a finished body into out: COBS and the delimiter; returns its length. */
unsigned frame_wire(uint8_t *out, const uint8_t *body, unsigned body_len);
/* Length frame_wire would give. */
unsigned frame_wire_len(const uint8_t *body, unsigned body_len);

/* Little-endian and big-endian field access, shared by the packers and the decoders. */
static inline void put_u16(uint8_t *p, uint32_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
static inline void put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);
}
static inline void put_u64(uint8_t *p, uint64_t v) { put_u32(p, (uint32_t)v); put_u32(p + 4, (uint32_t)(v >> 32)); }
static inline uint32_t get_u16(const uint8_t *p) { return (uint32_t)p[0] | (uint32_t)p[1] << 8; }
static inline uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

#endif
