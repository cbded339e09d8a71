/* The board parameters block and the compile-time buffer sizes of the firmware core.
 *
 * struct fw_params is firmware_model/firmware_params.py's FirmwareParams word for word: one board's
 * settings in 128 bytes at flash 0x200 (linker section .params, symbol fw_params), so one image
 * serves every board. The emulator and the user patch the block; the image is not rebuilt.
 */
#ifndef DUALSWEEP_PARAMS_H
#define DUALSWEEP_PARAMS_H

#include <stdint.h>

#define FW_PARAMS_ADDRESS    0x00000200u
#define FW_PARAMS_BYTES      128u
#define FW_PARAMS_MAGIC      0x50575344u   /* "DSWP" little-endian */
#define FW_PARAMS_LAYOUT     1u

/* Every field a little-endian u32, in FirmwareParams' order; the rest of the 128 bytes is zero. */
struct fw_params {
    uint32_t magic;
    uint32_t layout_version;
    uint32_t pclk_hz;               /* the system clock the PLL is set to (timers' and UART's PCLK) */
    uint32_t oscillator_hz;         /* the crystal into the PLL */
    uint32_t prescaler;             /* PR of every timer */
    uint32_t baud;
    uint32_t period_ticks;          /* nominal rotor period in timer ticks */
    uint32_t rotor_rate_mhz;
    uint32_t device_id;             /* u16 */
    uint32_t sensor_count;          /* 1..16: 4 timer captures, then PIO2_0..PIO2_11 */
    uint32_t stream;                /* StreamMode at power-on: 0 off, 1 per sweep, 2 per revolution, 3 per pulse */
    uint32_t status_interval_ms;    /* Status period at power-on, 0 = off */
    uint32_t lock_syncs;
    uint32_t unlock_misses;
    uint32_t sync_tolerance_us;
    uint32_t forward_broadcast;     /* 0 or 1 */
    uint32_t firmware_version;      /* major << 16 | minor << 8 | patch */
    uint32_t edge_buffer_entries;   /* at most EDGE_RING_MAX */
    uint32_t tx_buffer_bytes;       /* at most TX_RING_MAX */
    uint32_t reserved[32 - 19];     /* zero: pads the block to FW_PARAMS_BYTES */
};

_Static_assert(sizeof(struct fw_params) == FW_PARAMS_BYTES, "the parameters block is 128 bytes");

/* Buffer sizes fixed at compile time (no heap). The defaults are the ARM image's, sized for the
 * LPC1313's 8 KB of SRAM and BoardConfig's defaults; native test builds pass bigger ones with -D so
 * any BoardConfig runs. A parameter above its maximum is refused by the loader, never truncated. */
#ifndef EDGE_RING_MAX
#define EDGE_RING_MAX 64u          /* edges from the capture/GPIO handlers to the main loop */
#endif
#ifndef TX_RING_MAX
#define TX_RING_MAX 1024u          /* software TX ring in front of the UART's 16-byte FIFO */
#endif
#ifndef PASS_FRAMES_MAX
#define PASS_FRAMES_MAX 32u        /* frames one main-loop pass can hold until they enter the TX ring */
#endif
#ifndef PASS_BYTES_MAX
#define PASS_BYTES_MAX TX_RING_MAX /* their bytes; a frame beyond either is counted as dropped (core.h) */
#endif

#define CORE_MAX_SENSORS 16u       /* 4 timer captures + PIO2_0..PIO2_11 */
#define CORE_GPIO_PINS   12u
#define CMD_QUEUE_MAX    4u        /* command frames waiting for the main loop (firmware.py CMD_QUEUE) */
#define CMD_FRAME_MAX    64u       /* protocol MAX_COMMAND_FRAME: longer is BAD_FRAME */
#define UART_FIFO_BYTES  16u

#endif
