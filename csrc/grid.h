/**
 * grid.h: the periodic (or sheared periodic) box as pair forces see it, and
 * the neighbour grid that finds candidate pairs in it (grid.c).
 *
 * A shear-periodic box of size Lx x Ly x Lz centred on 0 is surrounded by
 * images of itself.  The image displaced by +Lx in x is displaced in y by the
 * slip s(t) = Psi Lx t (mod Ly) and moves faster in y by Psi Lx (Psi the
 * shear rate, Psi = -1.5 OMEGA in REBOUND's convention): a particle leaving
 * through x = +Lx/2 re-enters at x - Lx with y - s and vy - Psi Lx, which is
 * exactly what REBOUND's shear boundary does (boundary.c, offsetp1).  The
 * slip is wrapped here into [-Ly/2, Ly/2) for either sign of Psi, so nothing
 * depends on REBOUND's ghost-box fmod (one box off for Psi > 0).
 *
 * Pairs are separated by the minimal-image convention: with every box side at
 * least three interaction ranges long (checked by rp_grid_pairs) each pair of
 * particles interacts through at most one image, the nearest one.  Particles
 * may be slightly outside the box in the middle of a step (REBOUND wraps them
 * only after the step): rp_box_wrap brings a copy back first.
 *
 * SI units: m, m/s, s.
 */
#ifndef RP_GRID_H
#define RP_GRID_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include "ringplug.h"

/* A particle as pair forces use it: a copy wrapped into the box (64 bytes,
 * one cache line). */
struct rp_body {
    double x, y, z, r;      /* position (m), radius (m) */
    double vx, vy, vz, m;   /* velocity (m/s), mass (kg) */
};

/* The box at one time. */
struct rp_box {
    int boundary;          /* REB_BOUNDARY_* of the simulation */
    int periodic_xy;       /* x and y periodic (boundary periodic or shear) */
    int periodic_z;        /* z periodic (REBOUND wraps z for periodic and shear) */
    int sheared;           /* boundary shear */
    double Lx, Ly, Lz;     /* box size (m) */
    double invLx, invLy, invLz;
    double hx, hy, hz;     /* 0.5*Lx, 0.5*Ly, 0.5*Lz (where periodic) */
    double Psi;            /* shear rate of the x images (1/s), 0 unless sheared */
    double slip;           /* y offset of the +x image at this time, in [-Ly/2, Ly/2) (m) */
    double dvy;            /* vy offset of the +x image, Psi Lx (m/s) */
};

/* The box of `r` at time r->t.  Returns 0, or -1 for an unsupported boundary
 * or a box with non-positive or non-finite size. */
int rp_box_of_simulation(const struct reb_simulation* r, struct rp_box* box);

/* Nearest integer of t without a library call (|t| < 2^62). */
static inline double rp_nearest(double t){
    const double f = (double)(int64_t)t;   /* truncation towards zero */
    const double d = t - f;
    return d >= 0.5 ? f + 1. : (d < -0.5 ? f - 1. : f);
}

/* Largest integer <= t without a library call (|t| < 2^62). */
static inline int64_t rp_floor(double t){
    int64_t i = (int64_t)t;
    return ((double)i > t) ? i - 1 : i;
}

/* Bounds of the box's inner part where rp_box_wrap moves nothing and every
 * coordinate is below RP_POS_MAX: a body with |x| < in[0], |y| < in[1] and
 * |z| < in[2] passes both tests (grid.c). */
void rp_box_inner(const struct rp_box* b, double in[3]);

/* Bring a copy of a particle into the box: x and y into [-L/2, L/2] (z too
 * if periodic), shifting y and vy by the slip and Psi Lx for every x wrap,
 * as REBOUND's shear boundary would. */
static inline void rp_box_wrap(const struct rp_box* b, struct rp_body* p){
    if (!b->periodic_xy) return;
    /* A body inside the box (nearly every one: the integrators wrap at the end of
     * each step) is left as it is: with |t| < 0.5 every nearest integer below is
     * +0.0, so nothing moves and y - Ly*(+0.0) is y, bit for bit.  One test
     * instead of three roundings (a NaN fails it and takes the full path). */
    const double tz = b->periodic_z ? p->z*b->invLz : 0.;
    if ((fabs(p->x*b->invLx) < 0.5) & (fabs(p->y*b->invLy) < 0.5) & (fabs(tz) < 0.5)) return;
    const double nx = rp_nearest(p->x*b->invLx);
    if (nx != 0.){
        p->x -= nx*b->Lx;
        p->y -= nx*b->slip;
        p->vy -= nx*b->dvy;
    }
    p->y -= b->Ly*rp_nearest(p->y*b->invLy);
    if (b->periodic_z) p->z -= b->Lz*rp_nearest(p->z*b->invLz);
}

/* Separation d = r_j' - r_i of j's nearest image j' from i, and the amount
 * dvy by which j' moves faster in y than j, for two wrapped bodies. */
static inline void rp_box_separation(const struct rp_box* b, const struct rp_body* pi,
                                     const struct rp_body* pj,
                                     double* dx, double* dy, double* dz, double* dvy){
    double x = pj->x - pi->x, y = pj->y - pi->y, z = pj->z - pi->z, v = 0.;
    if (b->periodic_xy){
        const double hx = b->hx, hy = b->hy;
        if (x > hx){            /* j's image at x_j - Lx is nearer */
            x -= b->Lx; y -= b->slip; v = -b->dvy;
        }else if (x < -hx){     /* j's image at x_j + Lx is nearer */
            x += b->Lx; y += b->slip; v = b->dvy;
        }
        /* |y| < 1.5 Ly here: one wrap is enough. */
        if (y >= hy) y -= b->Ly;
        else if (y < -hy) y += b->Ly;
        if (b->periodic_z){
            const double hz = b->hz;
            if (z >= hz) z -= b->Lz;
            else if (z < -hz) z += b->Lz;
        }
    }
    *dx = x; *dy = y; *dz = z; *dvy = v;
}

/* The half-sides inside which rp_box_separation moves nothing: it returns
 * d = r_j - r_i and dvy = 0 when |dx| <= q[0], |dy| < q[1] and |dz| < q[2]
 * (infinity along open sides), one test for nearly every pair. */
static inline void rp_box_quiet(const struct rp_box* b, double q[3]){
    q[0] = b->periodic_xy ? 0.5*b->Lx : INFINITY;
    q[1] = b->periodic_xy ? 0.5*b->Ly : INFINITY;
    q[2] = b->periodic_xy && b->periodic_z ? 0.5*b->Lz : INFINITY;
}

/* A candidate pair, i < j (particle indices). */
struct rp_pair {
    uint32_t i, j;
};

/* A body's column coordinates and index, as the grid's radix sort moves them. */
struct rp_grid_elem {
    int32_t kx, ky;
    uint32_t i, pad;
};

/* Most threads the grid build uses (more are not asked for on 2-64 cores). */
#define RP_GRID_MAX_THREADS 64

/* The neighbour grid: its buffers, reused from build to build.  Cells are
 * columns in x and y, numbered in the order of (x, y) column coordinates;
 * within a column the bodies are sorted by z. */
struct rp_grid {
    size_t cap_bodies;
    struct rp_grid_elem* elem[2];   /* the radix sort's two buffers */
    uint32_t* order;        /* body indices grouped by column, ascending z within one */
    double* zs;             /* z of order[s] */
    double* zi;             /* z of body i */
    size_t cap_cells;
    int32_t* cell_key;      /* 2 per column: integer column coordinates (x, y) */
    uint32_t* cell_start;   /* first slot in `order`, per column (+1 sentinel) */
    uint32_t* row_start;    /* first column of each x row of columns (+1 sentinel) */
    uint32_t* hist;         /* per-thread radix histograms */
    size_t cap_hist;
    struct rp_pair* part[RP_GRID_MAX_THREADS];   /* pairs found by threads 1.. */
    size_t part_cap[RP_GRID_MAX_THREADS];
};

/* Free the grid's buffers (the struct itself is the caller's). */
void rp_grid_free(struct rp_grid* g);

/* Status codes of rp_grid_pairs. */
enum {
    RP_GRID_OK = 0,
    RP_GRID_NOMEM = -1,
    RP_GRID_BOX_TOO_SMALL = -2,
    RP_GRID_TOO_FAR = -3,   /* a body more than 1e18 cells from the origin */
};

/* All pairs i < j of the N wrapped bodies whose nearest images are closer than
 * r_i + r_j + skin, appended to *pairs (a buffer of *cap entries, grown with
 * realloc as needed); their number is stored in *n_pairs.  `range` must be at
 * least max_i 2 r_i + skin: it sets the column width and the z window.  Cost
 * O(N + pairs checked), independent of the box volume: only occupied columns
 * are stored (in a hash table), so an empty 90% of the box costs nothing, and
 * a thick layer costs no more than a thin one of the same volume density.
 * `threads`: the thread setting (threads.h) of the build; the pairs come in
 * the same order for any thread count.
 * Returns RP_GRID_OK, or RP_GRID_BOX_TOO_SMALL when a periodic side is shorter
 * than three ranges (four along y for a sheared box), or RP_GRID_NOMEM. */
int rp_grid_pairs(struct rp_grid* g, const struct rp_box* box, const struct rp_body* b,
                  size_t N, double range, double skin,
                  struct rp_pair** pairs, size_t* cap, size_t* n_pairs, int threads);

/* For tests and benchmarks: the candidate pairs of r's particles (wrapped
 * into the box; range 2 max r + skin) as rp_grid_pairs finds them under the
 * thread setting `threads`, `repeats` times over the same buffers (for
 * timing): the first `cap` pairs written to out (i, j per pair), their number
 * returned, or an RP_GRID_* code (< 0; -10: a bad box or skin). */
long long rp_grid_pairs_sim(struct reb_simulation* r, double skin, int threads,
                            uint32_t* out, size_t cap, int repeats);

/* The smallest periodic box side (m) rp_grid_pairs accepts for an interaction
 * range `range`, along x, y (sheared or not) and z. */
double rp_grid_min_side(double range, int along_y_sheared);

#endif
