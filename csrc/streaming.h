/**
 * streaming.h: the part of the streaming-flux state (streaming.c) that Python
 * reads and resets (ringplug/streaming.py, checked against csrc/layout.c at
 * import).  SI units.
 */
#ifndef RP_STREAMING_H
#define RP_STREAMING_H

#include <stdint.h>
#include "ringplug.h"

/* Sums since the last read (see streaming.c). */
struct rp_streaming_sums {
    uint64_t steps;           /* steps summed */
    uint64_t n_cross_z;       /* z = 0 crossings counted */
    uint64_t n_cross_x;       /* x = 0 crossings counted */
    double time;              /* sum of the summed steps' lengths (s) */
    double q_z;               /* sum of m |v_z| over z = 0 crossings (kg m/s) */
    double q_x;               /* sum of m |v_x| over x = 0 crossings (kg m/s) */
};

/* The first members of the state shared by the two operators. */
struct rp_streaming_public {
    struct rp_force_head head;
    struct rp_streaming_sums sums;
};

#endif
