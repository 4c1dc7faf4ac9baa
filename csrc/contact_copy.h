/**
 * contact_copy.h: the exact contact operator's copy loop (contact.c), as one
 * particle's operations, so that ghill can run it inside its first drift loop.
 *
 * Before its pair sweeps the operator gives every particle ghill's first half
 * kick, takes a wrapped copy of it (struct rp_body) and the reductions that
 * decide whether the Verlet list is stale: a pass over REBOUND's particle array
 * right after ghill's own first drift pass, with only the acceleration update
 * between them.  When that update does nothing but what ghill can do per
 * particle (REBOUND's gravity "none", whose zeroing ghill does itself; no
 * REBOUNDx force but these contacts, which under ghill act through the
 * operator, and ringplug's self-gravity in a step between its refreshes, which
 * only adds its cached accelerations: gravity.c), ghill zeroes each particle's
 * acceleration, adds the cached gravity and does the copy right after drifting
 * it: the same operations on the same values (a = +0.0 + g, the kick adds
 * a*kick), so the same bits, and one or two passes over the particles fewer.  rp_contacts_copy_begin says whether that is the case and
 * fixes what the loop needs; rp_contacts_copy_done hands the reductions back,
 * and the operator then skips its own loop (contact.c).
 */
#ifndef RP_CONTACT_COPY_H
#define RP_CONTACT_COPY_H

#include <float.h>
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include "ringplug.h"
#include "grid.h"

struct rp_contacts_copy {
    void* state;             /* the contacts; NULL: the copy is not folded into this step */
    struct rp_box box;       /* at the mid-step time, when the operator copies */
    double psi;              /* shear rate (1/s) */
    double psi_dt;           /* Psi (t - t_build) (m/m) for the staleness test */
    double kick;             /* the half kick (s) */
    const double* ref;       /* 4 per particle: wrapped x, y, z and radius at the build */
    struct rp_body* body;    /* the copies */
    int with_window;         /* the speed bound of the operator's window */
    int with_list;           /* a list for these particles exists: staleness test */
    double in_x, in_y, in_z; /* rp_box_inner of the box: inside, no check or wrap to do */
    double sep_x, sep_y, sep_z;   /* half the box's periodic sides, else infinity */
    const double* add;       /* NULL, or the self-gravity's cached accelerations (3 per
                                particle), which ghill's loop adds before the kick */
    struct rebx_force* gravity;   /* the self-gravity force of `add` */
    /* The operator's free-flight rejection pass, run in the same loop block by
     * block right after the copy (rp_reject_block); reject = 0: left to it. */
    int reject;
    double hh;               /* half the step (s) */
    const uint32_t* row;     /* the current Verlet list (CSR, j ascending in a row) */
    const uint32_t* col;
    const uint32_t* erow;    /* per entry: its row (rp_list_transpose) */
    const uint8_t* flag;
    uint8_t* rej;            /* per entry: rejected */
    float* slack;            /* per entry: the rejection's margin (rp_reject_entries) */
    uint8_t* moved;          /* per particle: moved by a pair (zeroed here) */
    uint8_t* rstate;         /* per row: RP_ROW_* */
};

/* Row states of the exact operator's sweeps (contact.c): the row has an entry
 * the threaded free-flight test did not reject; has an entry with a non-zero
 * flag; holds a body some pair has moved in this step (set by the sweeps); its
 * test is still to do (an entry's body was not copied yet when ghill's loop
 * reached the row: the operator tests it). */
#define RP_ROW_LIVE 1u
#define RP_ROW_FLAGGED 2u
#define RP_ROW_DIRTY 4u
#define RP_ROW_PENDING 8u

/* From this many particles on by default (0: always).  ghill's first loop
 * copies downwards and tests each block's rows right after copying it: a row's
 * partners j > i were copied just before, a few hundred particles on in the
 * cache order (order.c), and are still in L1/L2, where the operator's separate
 * pass after the loop read them again from farther out.  Measured (callgrind,
 * T1 300 x 300 m, one thread, 100 steps after 200; benchmarks/BENCHMARKS.md,
 * eighth pass): instructions folded / separate 0.994 at N = 1432 (tau0 = 0.05),
 * 0.994 at 14324 (tau0 = 0.05, square box); at 14324, tau0 = 0.5 the rejection's
 * wall time per step 115 -> 59 us (profile build, median over 600 steps). */
#define RP_REJECT_FROM 0

/* The bits of the double 1e300 (IEEE 754 binary64). */
#define RP_BITS_1E300 UINT64_C(0x7e37e43c8800759c)

/* The reductions of the copy loop (max, &, |: exact in any order). */
struct rp_contacts_copy_sums {
    double rmax, v2max, u2max;
    int ok, radius_changed;
    uint64_t pending;        /* entries the folded rejection left pending (+) */
};

/* Called by ghill before its first drift, with r->t at the mid-step time and
 * the half kick it would give: whether the operator's copy loop may run inside
 * ghill's first loop in this step (and everything that loop needs).  Never
 * reports an error: a step the copy loop would refuse is left to it. */
struct rp_contacts_copy rp_contacts_copy_begin(struct reb_simulation* r, double dt, double kick);
/* Called by ghill after the loop: the reductions, for the operator. */
void rp_contacts_copy_done(struct reb_simulation* r, const struct rp_contacts_copy* c,
                           const struct rp_contacts_copy_sums* sums);

/* gravity.c: the cached self-gravity a step between refreshes only adds (or
 * NULL), and the note that ghill's loop added it in this step. */
const double* rp_gravity_cache_for_step(struct reb_simulation* r, struct rebx_force* f);
void rp_gravity_cache_added(struct reb_simulation* r, struct rebx_force* f);

/* Inlined into the loop whatever its size: the flags below are then constants. */
#if defined(__GNUC__)
#define RP_ALWAYS_INLINE static inline __attribute__((always_inline))
#else
#define RP_ALWAYS_INLINE static inline
#endif

/* One particle: the half kick, the checks, the wrapped copy, the list's reach
 * and staleness.  The reductions are in *rmax ... *radius_changed.  kick_on,
 * window and list must be c->kick != 0., c->with_window and c->with_list: as
 * arguments, a caller that knows them (ghill's loop, for the common case)
 * gets a loop without their tests (rp_contacts_copy_one takes them from c). */
RP_ALWAYS_INLINE void rp_contacts_copy_as(const struct rp_contacts_copy* c,
                                          struct reb_particle* p, size_t i, double* rmax,
                                          double* v2max, double* u2max, int* ok,
                                          int* radius_changed, int kick_on, int window,
                                          int list, const double* a_now){
    if (kick_on){
        /* a_now: the accelerations as the caller has just set them (bit for bit
         * p->ax, p->ay, p->az), or NULL to read them */
        const double kk = c->kick;
        p->vx += (a_now ? a_now[0] : p->ax)*kk;
        p->vy += (a_now ? a_now[1] : p->ay)*kk;
        p->vz += (a_now ? a_now[2] : p->az)*kk;
    }
    struct rp_body b = {p->x, p->y, p->z, p->r, p->vx, p->vy, p->vz, p->m};
    /* A body in the box's inner part (nearly all: the integrators wrap at the end
     * of each step) passes the position checks and needs no wrap (rp_box_inner):
     * one test instead of six and the wrap's own, the same flag and copy. */
    if (!(fabs(b.x) < c->in_x && fabs(b.y) < c->in_y && fabs(b.z) < c->in_z)){
        *ok &= (fabs(b.x) < RP_POS_MAX) & (fabs(b.y) < RP_POS_MAX)
            & (fabs(b.z) < RP_POS_MAX);   /* false for NaN */
        rp_box_wrap(&c->box, &b);
    }
    /* 0 < r, m < 1e300 (false for NaN) as one unsigned compare of the bits each:
     * a positive double's bits order as its value, the rest lie above 1e300's */
    uint64_t ur, um;
    memcpy(&ur, &b.r, sizeof ur);
    memcpy(&um, &b.m, sizeof um);
    if (!(ur - 1u < RP_BITS_1E300 - 1u && um - 1u < RP_BITS_1E300 - 1u)) *ok = 0;
    *rmax = b.r > *rmax ? b.r : *rmax;
    if (window){
        /* speed relative to the shear flow: bounds every pair's approach speed */
        const double wy = b.vy - c->psi*b.x;
        const double v2 = b.vx*b.vx + wy*wy + b.vz*b.vz;
        *v2max = v2 > *v2max ? v2 : *v2max;
        /* a finite v2 has finite vx, vz and wy, so a finite vy (psi x is finite
         * then too): the velocity checks are needed only when it is not */
        if (!(v2 <= DBL_MAX)){
            *ok &= (fabs(b.vx) <= DBL_MAX) & (fabs(b.vy) <= DBL_MAX) & (fabs(b.vz) <= DBL_MAX);
        }
    }else{
        *ok &= (fabs(b.vx) <= DBL_MAX) & (fabs(b.vy) <= DBL_MAX) & (fabs(b.vz) <= DBL_MAX);
    }
    if (list){
        const double* q = c->ref + 4*i;
        double dx = b.x - q[0], dy = b.y - q[1], dz = b.z - q[2];
        /* rp_box_separation moves nothing for |dx| <= Lx/2, |dy| < Ly/2 and
         * |dz| < Lz/2 (sep_*: those halves, or infinity where the box is open) */
        if (!(fabs(dx) <= c->sep_x && fabs(dy) < c->sep_y && fabs(dz) < c->sep_z)){
            const struct rp_body rb = {.x = q[0], .y = q[1], .z = q[2]};
            double dvy;
            rp_box_separation(&c->box, &rb, &b, &dx, &dy, &dz, &dvy);
        }
        dy -= c->psi_dt*q[0];
        const double u2 = dx*dx + dy*dy + dz*dz;
        *u2max = u2 > *u2max ? u2 : *u2max;
        /* compared as bits: the same as != for the valid radii this flag is
         * used with (a step with a radius <= 0 or NaN fails the checks above) */
        uint64_t uq;
        memcpy(&uq, &q[3], sizeof uq);
        *radius_changed |= ur != uq;
    }
    c->body[i] = b;
}

static inline void rp_contacts_copy_one(const struct rp_contacts_copy* c, struct reb_particle* p,
                                        size_t i, double* rmax, double* v2max, double* u2max,
                                        int* ok, int* radius_changed){
    rp_contacts_copy_as(c, p, i, rmax, v2max, u2max, ok, radius_changed, c->kick != 0.,
                        c->with_window, c->with_list, NULL);
}

/* A margin (m) far above the rounding of the rejection test's gap (positions of
 * at most the box's size, a few roundings each per move): below, rp_reject_entries. */
static inline double rp_reject_tol(const struct rp_box* box){
    return 1e-10*(box->Lx + box->Ly + box->Lz);
}

/* The free-flight rejection of the operator's pairs (rp_op_pair's cheap test, the
 * same expressions bit for bit) for the entries [p0, p1) of whole rows at the
 * bodies' state before the sweeps (erow: each entry's row; the rows' rstate
 * zeroed before): rej per entry, and each row's RP_ROW_LIVE / FLAGGED bits.  One
 * loop over the entries, not one per row, whose lengths (mostly 0, 1 or 2 in a
 * ring) the branch predictor cannot guess.  An entry whose partner j lies above
 * `last` (not copied yet) makes its row pending (returned: their count); the
 * operator tests that row again.
 * slack per entry: gap - |v| h/2 - tol, rounded down (to float).  In real
 * arithmetic a pair's gap falls by at most the bodies' displacements and its
 * relative speed rises by at most their velocity changes, so while the bodies'
 * moves since this test (bounded per body by the sweeps: sum of |dx| + h/2 |dv|)
 * add up to less than slack the test still rejects the pair, with a margin tol
 * above its rounding: the sweeps skip it without testing it again. */
static inline uint64_t rp_reject_entries(const struct rp_box* box, const struct rp_body* body,
                                         const uint32_t* erow, const uint32_t* col,
                                         const uint8_t* flag, uint8_t* rej, float* slack,
                                         uint8_t* rstate, uint32_t p0, uint32_t p1, double hh,
                                         size_t last){
    const double tol = rp_reject_tol(box);
    double quiet[3];
    rp_box_quiet(box, quiet);
    const double qx = quiet[0], qy = quiet[1], qz = quiet[2];
    uint64_t pending = 0;
    for (uint32_t p = p0; p < p1; p++){
        const uint32_t i = erow[p], j = col[p];
        if (j > last){
            rstate[i] |= RP_ROW_PENDING;
            pending++;
            continue;
        }
        const struct rp_body* bi = &body[i];
        const struct rp_body* bj = &body[j];
        double dx = bj->x - bi->x, dy = bj->y - bi->y, dz = bj->z - bi->z, dvy = 0.;
        if (!(fabs(dx) <= qx && fabs(dy) < qy && fabs(dz) < qz)){
            rp_box_separation(box, bi, bj, &dx, &dy, &dz, &dvy);
        }
        const double gap = sqrt(dx*dx + dy*dy + dz*dz) - (bi->r + bj->r);
        /* without a branch on gap > 0 (pairs in contact and not alternate along a
         * dense row: a mispredicted branch each time) */
        const double vx = bi->vx - bj->vx, vy = bi->vy - bj->vy - dvy, vz = bi->vz - bj->vz;
        const double v2 = vx*vx + vy*vy + vz*vz;
        const uint8_t out = (gap > 0.) & (gap*gap > v2*hh*hh);
        rej[p] = out;
        /* x - 2^-23 |x| then rounded to float lies below x */
        const double m = gap - sqrt(v2)*hh - tol;
        slack[p] = (float)(m - fabs(m)*0x1p-23);
        rstate[i] |= (uint8_t)((out ? 0u : RP_ROW_LIVE) | (flag[p] ? RP_ROW_FLAGGED : 0u));
    }
    return pending;
}

/* Rows [b0, b1) of the chunk [.., hi) ghill's first loop copies downwards, once
 * it has copied every body from b0 up to hi: the rows with all partners below hi
 * are tested, the others (partners in a later thread's chunk) left pending. */
static inline uint64_t rp_reject_block(const struct rp_contacts_copy* c, size_t b0, size_t b1,
                                       size_t hi){
    memset(c->moved + b0, 0, b1 - b0);
    memset(c->rstate + b0, 0, b1 - b0);
    return rp_reject_entries(&c->box, c->body, c->erow, c->col, c->flag, c->rej, c->slack,
                             c->rstate, c->row[b0], c->row[b1], c->hh, hi - 1);
}

#endif
