/* The sync pulse-pair code as integer tick windows (firmware_model/sync_spec.py). */
#ifndef DUALSWEEP_SYNC_SPEC_H
#define DUALSWEEP_SYNC_SPEC_H

#include "core.h"

/* (axis, station, bit) of a pulse pair: P1 width w1, P1 rise -> P2 rise gap, P2 width w2. Returns 0
 * when any of the three is out of every window (SyncSpec.classify's None). */
int sync_classify(const struct sync_spec *spec, int64_t w1, int64_t gap, int64_t w2,
                  unsigned *axis, unsigned *station, unsigned *bit);

/* The axis whose P1 width window holds width, or -1: a pulse that can be no sync's P1. */
int sync_find_p1(const struct sync_spec *spec, int64_t width);

#endif
