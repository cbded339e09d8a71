/* host/native/sweep.c's interface: a Sweep frame's pulses to angles and times (centre timing). */
#include <stdint.h>

#define SWEEP_MAX_PULSES 64     /* the seen mask's bits */
#define SWEEP_OK 0
#define SWEEP_TOO_MANY 4        /* more pulses than SWEEP_MAX_PULSES */

int sweep_centre_angles(const char *payload, int n, uint64_t sync, double scale, double tick_hz, double *z,
                        double *times, int *counts, uint64_t *seen_mask);
