/**
 * streaming.h: the part of the streaming-flux state (streaming.c) that Python
 * reads and resets (ringplug/streaming.py, checked against csrc/layout.c at
 * import).  SI units.
 */
#ifndef RP_STREAMING_H
#define RP_STREAMING_H

#include <math.h>
#include <stdint.h>
#include <string.h>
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

/* ---- The streaming flux folded into ghill's own particle loops ----------
 *
 * Under ghill the two operators sit right around the integrator step (nothing
 * that moves a particle runs between them and the step): then ghill records
 * the start state in its first drift loop and tests the crossings in its last
 * loop, and the operators skip the two passes over the particles they would
 * otherwise make (streaming.c).  Every other integrator, and ghill in any other
 * arrangement, leaves the work to the operators. */

/* What ghill's loops need for one step: from rp_streaming_fold_begin. */
struct rp_streaming_fold {
    void* state;          /* NULL: nothing to fold into this step */
    double* start;        /* 4 per particle: x, z, vx, vz at the start of the step */
    uint8_t* mark;        /* 1 per particle: bit 0 crossed z = 0, bit 1 crossed x = 0 */
    double half_Lx, half_Lz;   /* half the periodic box (INFINITY: none) */
    int test;             /* 1: ghill's last loop also tests the crossings */
};

/* Called by ghill once per step before its first drift: whether the streaming
 * start of this step was left to it (and the crossing test of its end). */
struct rp_streaming_fold rp_streaming_fold_begin(struct reb_simulation* r);
/* Called by ghill after its first drift loop recorded every particle's start,
 * and, if f->test, after its last loop marked the crossings, with their counts. */
void rp_streaming_fold_started(const struct rp_streaming_fold* f);
void rp_streaming_fold_tested(const struct rp_streaming_fold* f, uint64_t n_cross_z,
                              uint64_t n_cross_x);

/* The start record of one particle (before the step). */
static inline void rp_streaming_record(double* q, const struct reb_particle* p){
    q[0] = p->x;
    q[1] = p->z;
    q[2] = p->vx;
    q[3] = p->vz;
}

/* The crossing mark of one particle after the step, from its start record q:
 * bit 0 z changed sign, bit 1 x changed sign (sign bits, as numpy's signbit),
 * each only for a move shorter than half the periodic box (a passage through a
 * periodic face is no crossing); counted in *n_z, *n_x. */
static inline void rp_streaming_mark(const double* q, const struct reb_particle* p,
                                     double half_Lx, double half_Lz, uint8_t* mark,
                                     uint64_t* n_z, uint64_t* n_x){
    /* Nearly every particle keeps both signs: one test of the two sign bits'
     * differences (the bits' xor; NaN has a sign bit too, as in signbit), the
     * moves only after a change. */
    uint64_t qz, pz, qx, px;
    memcpy(&qz, &q[1], sizeof qz);
    memcpy(&pz, &p->z, sizeof pz);
    memcpy(&qx, &q[0], sizeof qx);
    memcpy(&px, &p->x, sizeof px);
    if (((qz ^ pz) | (qx ^ px)) >> 63 == 0){
        *mark = 0;
        return;
    }
    const unsigned cz = signbit(q[1]) != signbit(p->z) && fabs(p->z - q[1]) < half_Lz;
    const unsigned cx = signbit(q[0]) != signbit(p->x) && fabs(p->x - q[0]) < half_Lx;
    *mark = (uint8_t)(cz | cx << 1);
    *n_z += cz;
    *n_x += cx;
}

#endif
