/**
 * gravity.c: self-gravity refreshed every few steps (REBOUNDx force
 * "ringplug_gravity").
 *
 * The reference study evaluates self-gravity only every 50 steps and reuses
 * the accelerations in between: the ring's gravitational field changes on the
 * orbital time scale, contacts on a much shorter one.  This force computes the
 * self-gravity at the first force evaluation of every `every`-th step
 * (steps_done % every == 0, so a run resumed from a checkpoint taken at such a
 * step refreshes exactly when an uninterrupted run would), caches it per
 * particle, and adds the cached value at every other evaluation.  The
 * simulation's own gravity must be "none" so REBOUND does not compute it again.
 *
 * Modules:
 *   REB_GRAVITY_TREE, REB_GRAVITY_BASIC  REBOUND's own tree (with its shear
 *       ghost boxes) or direct summation, called at the refresh.
 *   RP_GRAVITY_CUTOFF  the reference study's pairwise cut-off gravity
 *       (its Appendix A): point masses closer than the cut-off R attract as
 *           a_i += G m_j (r_j - r_i)/(|r_j - r_i|^2 + eps^2)^(3/2),
 *       each pair once, through the nearest shear-periodic image of the
 *       partner, the same force applied with opposite signs to both members
 *       so the centre-of-mass invariants u, w stay at round-off.  eps is an
 *       optional Plummer softening (m, 0 = Newton); the cut-off applies to the
 *       unsoftened distance.  The images: the copy of the box displaced by
 *       +Lx in x is displaced in y by the slip Psi Lx t wrapped into
 *       [-Ly/2, Ly/2) at the current r->t (rp_box_of_simulation, for either
 *       sign of Psi, where REBOUND's ghost boxes are one box off for Psi > 0),
 *       y is periodic, z is not (ring particles never come near REBOUND's z
 *       faces); boundary "periodic" has no slip, "none"/"open" no images.
 *       Nearest images are unique only when R <= Lx/2 and R <= Ly/2 (the
 *       minimum-image convention): a larger R is refused.  Neighbours come
 *       from the cell grid of dgrid.h over the particles' own x extent and the
 *       box's y period, so a build is O(N) and a mostly empty (T2) box costs
 *       nothing extra; each particle tries only the cells that can hold a
 *       partner within R of it, and each pair is visited once, from its
 *       member of lower slot in the grid's order.  The sums follow an order
 *       fixed by the grid alone: the same bits for any thread count, and from
 *       the SSE2 and the AVX2 kernels alike (chosen at run time by the CPU;
 *       RP_CUTOFF_ISA_*).
 *
 * Parameters (struct rp_gravity):
 *   module    (int, REB_GRAVITY_TREE, REB_GRAVITY_BASIC or RP_GRAVITY_CUTOFF, required)
 *   every     (uint64, steps between refreshes, >= 1, required)
 *   cutoff    (double, m, > 0, RP_GRAVITY_CUTOFF only, required there)
 *   softening (double, m, >= 0, RP_GRAVITY_CUTOFF only, default 0)
 * Counters: refreshes (number of gravity evaluations so far).
 */
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "ringplug.h"
#include "grid.h"
#include "dgrid.h"
#include "threads.h"

#ifndef RP_ALWAYS_INLINE
#if defined(__GNUC__)
#define RP_ALWAYS_INLINE static inline __attribute__((always_inline))
#else
#define RP_ALWAYS_INLINE static inline
#endif
#endif

/* ringplug's own module; REBOUND's REB_GRAVITY_* values are all >= 0. */
#define RP_GRAVITY_CUTOFF (-1)

/* The module code of a gravity module name ("tree", "basic": REBOUND's
 * REB_GRAVITY_TREE, REB_GRAVITY_BASIC from rebound.h; "cutoff":
 * RP_GRAVITY_CUTOFF), or INT_MIN for another name.  Python takes the codes
 * from here instead of repeating REBOUND's values. */
int rp_gravity_module(const char* name){
    if (name == NULL) return INT_MIN;
    if (strcmp(name, "tree") == 0) return REB_GRAVITY_TREE;
    if (strcmp(name, "basic") == 0) return REB_GRAVITY_BASIC;
    if (strcmp(name, "cutoff") == 0) return RP_GRAVITY_CUTOFF;
    return INT_MIN;
}

#define RP_NEVER UINT64_MAX

struct rp_gravity {
    struct rp_force_head head;
    int module;
    uint64_t every;
    uint64_t refreshed_at;   /* steps_done of the last refresh, RP_NEVER if none */
    size_t N_cache;
    size_t N_allocated;
    double* acc;             /* 3 per particle: cached gravitational acceleration */
    double* saved;           /* 3 per particle: scratch for the other forces' accelerations */
    int64_t refreshes;
    double cutoff;           /* RP_GRAVITY_CUTOFF: cut-off radius (m) */
    double softening;        /* RP_GRAVITY_CUTOFF: Plummer softening length (m) */
    double* xyzm;            /* RP_GRAVITY_CUTOFF: 4 per particle, positions and masses */
    int threads;             /* thread setting (threads.h) */
    int added;               /* ghill added the cache in its first loop at step added_step */
    uint64_t added_step;
};

static void rp_gravity_free(void* p){
    struct rp_gravity* g = p;
    free(g->acc);
    free(g->saved);
    free(g->xyzm);
    free(g);
}

/* ------------------------------------------------- the cut-off kernel --- */

/* The cell grid of the cut-off gravity: cells at least R/reach wide (a little
 * more: see rp_gravity_cutoff_accelerations_isa), reach = 2 ... RP_CUTOFF_REACH
 * by the density, and each query scans, column by column, only the rows of
 * cells within sqrt(R^2 - dx^2) of its own position (dx: its distance to the
 * column).  The pairs tried then cover about (1 + 4/(pi reach)) times the
 * disc of radius R (1.16 for reach 8), against 2.0 for the square stencil of
 * 5 x 5 cells R/2 wide used before. */
#define RP_CUTOFF_REACH 8
/* At most two row ranges (the y wrap) per column, at most 2 reach + 2 columns. */
#define RP_CUTOFF_RANGES (2*(2*RP_CUTOFF_REACH + 3))
/* Scratch of rp_cutoff_range: the query's terms, per partner. */
#define RP_CUTOFF_CHUNK 256
/* The query's sums are taken in this many interleaved partial sums, partner
 * k of a range into sum k % RP_CUTOFF_LANES, then added as (0 + 1) + (2 + 3):
 * the order is fixed by the grid alone, whatever vector width the compiler
 * picks (the SSE2 and the AVX2 kernels below give the same bits). */
#define RP_CUTOFF_LANES 4
#if defined(__GNUC__)
#define RP_CUTOFF_V2 1   /* GCC's and Clang's vector types: one add per lane, in order */
typedef double rp_v2 __attribute__((vector_size(2*sizeof(double))));
#endif

/* The kernels' instruction sets: the build's own (x86-64: SSE2), and an AVX2
 * copy chosen at run time where the CPU has it.  No FMA in either (target
 * "avx2" does not enable it, and -std=c99 keeps GCC from contracting a*b + c),
 * so both round every operation alike. */
#define RP_CUTOFF_ISA_BEST 0
#define RP_CUTOFF_ISA_BASE 1
#define RP_CUTOFF_ISA_AVX2 2
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__AVX2__) && defined(__has_attribute)
#if __has_attribute(target)
#define RP_CUTOFF_HAVE_AVX2 1
#endif
#endif

struct rp_cutoff_work {
    const struct rp_dgrid* g;
    const double *X, *Y, *Z, *M;   /* cell order */
    double *AX, *AY, *AZ;
    double Lyp, half_Ly;           /* y period and half of it (0, inf: none) */
    double R2, eps2, G;
    double Rp;                     /* the cut-off with a margin for round-off (m) */
    double pad;                    /* margin on the cells' boundaries (m) */
    double Lx, slip, invLy;        /* the box (periodic only) */
    double face_x;                 /* queries through the x faces: x > face_x */
    int n, reach;
};

/* Add the pairs between the query (position q, mass mk) and the particles in
 * slots [lo, hi): the same force with opposite signs on both members; the
 * query's terms go into its partial sums s[3][RP_CUTOFF_LANES].  The loop has
 * no branch and no reduction, so it vectorises (its square roots and
 * divisions are the cost). */
RP_ALWAYS_INLINE void rp_cutoff_range(int lo, int hi,
                                      const double* restrict X, const double* restrict Y,
                                      const double* restrict Z, const double* restrict M,
                                      double* restrict AX, double* restrict AY,
                                      double* restrict AZ, double qx, double qy, double qz,
                                      double mk, double Ly, double half_Ly, double R2,
                                      double eps2, double G,
                                      double s[restrict 3][RP_CUTOFF_LANES]){
    double P[3][RP_CUTOFF_CHUNK];
    for (int b0 = lo; b0 < hi; b0 += RP_CUTOFF_CHUNK){
        const int n = (hi - b0 < RP_CUTOFF_CHUNK) ? hi - b0 : RP_CUTOFF_CHUNK;
        const double* restrict Xb = X + b0;
        const double* restrict Yb = Y + b0;
        const double* restrict Zb = Z + b0;
        const double* restrict Mb = M + b0;
        double* restrict AXb = AX + b0;
        double* restrict AYb = AY + b0;
        double* restrict AZb = AZ + b0;
        double* restrict px = P[0];
        double* restrict py = P[1];
        double* restrict pz = P[2];
        for (int b = 0; b < n; b++){
            const double dx = Xb[b] - qx;
            double dy = Yb[b] - qy;
            dy -= dy > half_Ly ? Ly : 0.;     /* nearest y image (both within the box) */
            dy += dy < -half_Ly ? Ly : 0.;
            const double dz = Zb[b] - qz;
            const double r2 = dx*dx + dy*dy + dz*dz;
            const double s2 = r2 + eps2;
            const double q0 = G/(s2*sqrt(s2));
            /* Coincident particles (r2 = 0) and pairs beyond the cut-off: nothing. */
            const double q = ((r2 < R2) & (r2 > 0.)) ? q0 : 0.;
            const double tx = q*dx, ty = q*dy, tz = q*dz;
            AXb[b] -= mk*tx;
            AYb[b] -= mk*ty;
            AZb[b] -= mk*tz;
            px[b] = Mb[b]*tx;
            py[b] = Mb[b]*ty;
            pz[b] = Mb[b]*tz;
        }
        /* Whole groups of four partners, then the last partial group (its
         * partner l into lane l, as if the group were padded with +0). */
        const int n4 = n/RP_CUTOFF_LANES*RP_CUTOFF_LANES;
#ifdef RP_CUTOFF_V2
        /* The compiler's vectoriser would take these sums one by one in order;
         * vectors of two lanes take them four at a time, lane by lane. */
        rp_v2 s0[3], s1[3];
        for (int k = 0; k < 3; k++){
            memcpy(&s0[k], s[k], sizeof(rp_v2));
            memcpy(&s1[k], s[k] + 2, sizeof(rp_v2));
        }
        for (int b = 0; b < n4; b += RP_CUTOFF_LANES){
            for (int k = 0; k < 3; k++){
                rp_v2 v0, v1;
                memcpy(&v0, P[k] + b, sizeof(v0));
                memcpy(&v1, P[k] + b + 2, sizeof(v1));
                s0[k] += v0;
                s1[k] += v1;
            }
        }
        for (int k = 0; k < 3; k++){
            memcpy(s[k], &s0[k], sizeof(rp_v2));
            memcpy(s[k] + 2, &s1[k], sizeof(rp_v2));
        }
#else
        for (int b = 0; b < n4; b += RP_CUTOFF_LANES){
            for (int l = 0; l < RP_CUTOFF_LANES; l++){
                s[0][l] += px[b + l];
                s[1][l] += py[b + l];
                s[2][l] += pz[b + l];
            }
        }
#endif
        for (int l = 0; l < n - n4; l++){
            s[0][l] += px[n4 + l];
            s[1][l] += py[n4 + l];
            s[2][l] += pz[n4 + l];
        }
    }
}

/* Append the slots [start of row j0, end of row j1] of column ix from slot
 * `from` on to the ranges, merged with the last one where they meet. */
RP_ALWAYS_INLINE int rp_cutoff_push(const struct rp_dgrid* g, int ix, int j0, int j1,
                                    int from, int nr, int* lo, int* hi){
    int l = g->start[ix*g->ny + j0];
    const int h = g->start[ix*g->ny + j1 + 1];
    if (l < from) l = from;
    if (l >= h) return nr;
    if (nr > 0 && hi[nr - 1] == l){
        hi[nr - 1] = h;
    }else{
        lo[nr] = l;
        hi[nr] = h;
        nr++;
    }
    return nr;
}

/* Slot ranges [lo, hi) of the cells that can hold a particle within the
 * cut-off of the point (qx, qy): columns cx0 ... cx1 at most, in each the rows
 * within sqrt(Rp^2 - dx^2) of qy (dx: the distance to the column; y wrapped
 * when periodic), in increasing slot order, only slots >= from.  With from =
 * the query's slot + 1 (its own copy of the box) each pair is visited once,
 * from its member of lower slot: a pair within the cut-off lies in the ranges
 * of both members (the margins pad and Rp - R cover the round-off of the
 * cells' boundaries and of r2 < R2). */
RP_ALWAYS_INLINE int rp_cutoff_window(const struct rp_cutoff_work* w, double qx, double qy,
                                      int cx0, int cx1, int from, int* lo, int* hi){
    const struct rp_dgrid* g = w->g;
    const double Rp = w->Rp, pad = w->pad;
    int ix0 = rp_dgrid_cell_x(g, qx - Rp), ix1 = rp_dgrid_cell_x(g, qx + Rp);
    if (ix0 < cx0) ix0 = cx0;
    if (ix1 > cx1) ix1 = cx1;
    if (ix1 > ix0 + 2*w->reach + 1) ix1 = ix0 + 2*w->reach + 1;   /* (cells >= Rp/reach) */
    const int ny = g->ny;
    int nr = 0;
    for (int ix = ix0; ix <= ix1; ix++){
        const double xl = g->x0 + ix*g->hx - pad, xh = g->x0 + (ix + 1)*g->hx + pad;
        const double d = qx < xl ? xl - qx : (qx > xh ? qx - xh : 0.);
        const double h2 = Rp*Rp - d*d;
        if (!(h2 > 0.)) continue;
        const double hw = sqrt(h2);
        if (!g->periodic_y){
            nr = rp_cutoff_push(g, ix, rp_dgrid_cell_y(g, qy - hw), rp_dgrid_cell_y(g, qy + hw),
                                from, nr, lo, hi);
            continue;
        }
        const double f0 = floor((qy - hw - g->y0)/g->hy), f1 = floor((qy + hw - g->y0)/g->hy);
        if (!(f1 - f0 + 1. < (double)ny)){   /* the window holds the whole period */
            nr = rp_cutoff_push(g, ix, 0, ny - 1, from, nr, lo, hi);
            continue;
        }
        int j0 = (int)f0, j1 = (int)f1;
        while (j0 < 0){ j0 += ny; j1 += ny; }
        while (j0 >= ny){ j0 -= ny; j1 -= ny; }
        if (j1 < ny){
            nr = rp_cutoff_push(g, ix, j0, j1, from, nr, lo, hi);
        }else{   /* through the y face: the low rows, then the high ones */
            nr = rp_cutoff_push(g, ix, 0, j1 - ny, from, nr, lo, hi);
            nr = rp_cutoff_push(g, ix, j0, ny - 1, from, nr, lo, hi);
        }
    }
    return nr;
}

/* One query: its pairs with the slots of its window; its own sum added. */
RP_ALWAYS_INLINE void rp_cutoff_query(const struct rp_cutoff_work* w, int a, double qx,
                                      double qy, int cx0, int cx1, int from){
    int lo[RP_CUTOFF_RANGES], hi[RP_CUTOFF_RANGES];
    double s[3][RP_CUTOFF_LANES] = {{0.}};
    const int nr = rp_cutoff_window(w, qx, qy, cx0, cx1, from, lo, hi);
    for (int r = 0; r < nr; r++){
        rp_cutoff_range(lo[r], hi[r], w->X, w->Y, w->Z, w->M, w->AX, w->AY, w->AZ, qx, qy,
                        w->Z[a], w->M[a], w->Lyp, w->half_Ly, w->R2, w->eps2, w->G, s);
    }
    w->AX[a] += (s[0][0] + s[0][1]) + (s[0][2] + s[0][3]);
    w->AY[a] += (s[1][0] + s[1][1]) + (s[1][2] + s[1][3]);
    w->AZ[a] += (s[2][0] + s[2][1]) + (s[2][2] + s[2][3]);
}

/* The queries of x columns [c0, c1) of the grid in slot order, pairs inside the
 * box and through the y faces; a query writes to its own and the next
 * w->reach columns only. */
RP_ALWAYS_INLINE void rp_cutoff_columns_body(const struct rp_cutoff_work* w, int c0, int c1){
    const struct rp_dgrid* g = w->g;
    for (int ix = c0; ix < c1; ix++){
        const int a1 = g->start[(ix + 1)*g->ny];
        for (int a = g->start[ix*g->ny]; a < a1; a++){
            rp_cutoff_query(w, a, w->X[a], w->Y[a], ix, ix + w->reach, a + 1);
        }
    }
}

/* Pairs through the x faces, visited from the member near the +x face only:
 * its image in the -x copy of the box is at x - Lx, y - slip.  (Lx >= 2R: no
 * pair is near through both copies.) */
RP_ALWAYS_INLINE void rp_cutoff_faces_body(const struct rp_cutoff_work* w){
    for (int a = 0; a < w->n; a++){
        if (!(w->X[a] > w->face_x)) continue;
        double qy = w->Y[a] - w->slip;
        qy -= w->g->Ly*rp_nearest(qy*w->invLy);
        rp_cutoff_query(w, a, w->X[a] - w->Lx, qy, 0, w->g->nx - 1, 0);
    }
}

static void rp_cutoff_columns_base(const struct rp_cutoff_work* w, int c0, int c1){
    rp_cutoff_columns_body(w, c0, c1);
}

static void rp_cutoff_faces_base(const struct rp_cutoff_work* w){
    rp_cutoff_faces_body(w);
}

#ifdef RP_CUTOFF_HAVE_AVX2
__attribute__((target("avx2")))
static void rp_cutoff_columns_avx2(const struct rp_cutoff_work* w, int c0, int c1){
    rp_cutoff_columns_body(w, c0, c1);
}

__attribute__((target("avx2")))
static void rp_cutoff_faces_avx2(const struct rp_cutoff_work* w){
    rp_cutoff_faces_body(w);
}
#endif

/* Whether the AVX2 kernel can run here (built, and the CPU and OS have it). */
int rp_gravity_cutoff_has_avx2(void){
#ifdef RP_CUTOFF_HAVE_AVX2
    return __builtin_cpu_supports("avx2") ? 1 : 0;
#else
    return 0;
#endif
}

/* Status codes of rp_gravity_cutoff_accelerations. */
#define RP_CUTOFF_ENOMEM (-1)
#define RP_CUTOFF_EBADARG (-2)
#define RP_CUTOFF_ENOISA (-3)

/**
 * The cut-off gravity of n point masses (see the head comment), as
 * accelerations acc[3i + a] (m/s^2), overwritten.
 *
 * x, y, z (m), m (kg): the particles.  periodic: 1 for a (sheared) periodic
 * box Lx x Ly (m) centred on 0 whose +x image is displaced by `slip` (m) in y,
 * with Lx, Ly >= 2 cutoff; 0 for no images (Lx, Ly, slip unused).  Particles
 * may lie outside the box: they are wrapped into it first (x into
 * [-Lx/2, Lx/2) shifting y by the slip, y into [-Ly/2, Ly/2)), as REBOUND's
 * boundary would.  cutoff (m) > 0, softening (m) >= 0, G (m^3 kg^-1 s^-2).
 * threads: the thread setting (threads.h).  isa: RP_CUTOFF_ISA_BEST (the AVX2
 * kernel where the CPU has it), _BASE (the build's own), _AVX2 (that one, or
 * RP_CUTOFF_ENOISA where it cannot run); all give the same bits.  Returns 0,
 * RP_CUTOFF_EBADARG (arguments out of range, non-finite positions),
 * RP_CUTOFF_ENOMEM or RP_CUTOFF_ENOISA.  Cost O(n + pairs within the windows).
 *
 * Threads: a query writes to its partners, which lie in its own and the next
 * `reach` x columns of the grid.  Strips of w = ceil(reach/2) columns are
 * therefore swept in p = ceil(reach/w) + 1 passes (3), strip k in pass k % p,
 * each strip by one thread in slot order: the strips of one pass lie p strips
 * apart and write disjoint particles, and every sum is taken in an order fixed
 * by the grid alone, so any thread count gives the same bits.  The queries
 * through the x faces follow in one serial pass.
 */
int rp_gravity_cutoff_accelerations_isa(int n, const double* x, const double* y,
                                        const double* z, const double* m, int periodic,
                                        double Lx, double Ly, double slip, double cutoff,
                                        double softening, double G, double* acc,
                                        int threads, int isa){
    if (n < 0 || !(cutoff > 0.) || !isfinite(cutoff) || !(softening >= 0.)
            || !isfinite(softening) || !isfinite(G)) return RP_CUTOFF_EBADARG;
    if (periodic && !(isfinite(Lx) && isfinite(Ly) && isfinite(slip)
                      && Lx >= 2.*cutoff && Ly >= 2.*cutoff)) return RP_CUTOFF_EBADARG;
    if (isa != RP_CUTOFF_ISA_BEST && isa != RP_CUTOFF_ISA_BASE && isa != RP_CUTOFF_ISA_AVX2)
        return RP_CUTOFF_EBADARG;
    const int avx2 = isa == RP_CUTOFF_ISA_BASE ? 0 : rp_gravity_cutoff_has_avx2();
    if (isa == RP_CUTOFF_ISA_AVX2 && !avx2) return RP_CUTOFF_ENOISA;
    if (n == 0) return 0;
    const size_t N = (size_t)n;
    const int nt = rp_threads_for(threads, N);
    double* w = malloc(9*N*sizeof(double));
    if (w == NULL) return RP_CUTOFF_ENOMEM;
    double *wx = w, *wy = w + N;                       /* wrapped, particle order */
    double *X = w + 2*N, *Y = w + 3*N, *Z = w + 4*N, *M = w + 5*N;   /* cell order */
    double *AX = w + 6*N, *AY = w + 7*N, *AZ = w + 8*N;
    double xlo = INFINITY, xhi = -INFINITY, ylo = INFINITY, yhi = -INFINITY;
    const double invLx = periodic ? 1./Lx : 0., invLy = periodic ? 1./Ly : 0.;
    int bad = 0;
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1) \
        reduction(min:xlo, ylo) reduction(max:xhi, yhi) reduction(|:bad)
    for (size_t i = 0; i < N; i++){
        double xi = x[i], yi = y[i];
        if (!(isfinite(xi) && isfinite(yi) && isfinite(z[i]) && isfinite(m[i]))){
            bad = 1;
            xi = yi = 0.;
        }
        if (periodic){
            /* a runaway position, or one whose box index rp_nearest cannot cast */
            if (!(fabs(xi) < RP_POS_MAX && fabs(yi) < RP_POS_MAX
                  && fabs(xi*invLx) < RP_POS_MAX && fabs(yi*invLy) < RP_POS_MAX)){
                bad = 1;
                xi = yi = 0.;
            }
            const double sx = rp_nearest(xi*invLx);
            xi -= sx*Lx;
            yi -= sx*slip;
            yi -= Ly*rp_nearest(yi*invLy);
        }
        wx[i] = xi;
        wy[i] = yi;
        if (xi < xlo) xlo = xi;
        if (xi > xhi) xhi = xi;
        if (yi < ylo) ylo = yi;
        if (yi > yhi) yhi = yi;
    }
    if (bad){
        free(w);
        return RP_CUTOFF_EBADARG;
    }
    /* x: the particles' own extent (a mostly empty box costs nothing);
     * y: the period, or the extent without images.  Margins: pad (a million
     * times the round-off of the coordinates) on the cells' boundaries, Rp =
     * R + 2 pad for the windows, and cells at least (Rp + 2 pad)/reach wide, so
     * that no partner of a query lies more than `reach` columns on. */
    const double y0 = periodic ? -0.5*Ly : ylo, Wy = periodic ? Ly : yhi - ylo;
    const double pad = 1e-12*(fabs(xlo) + fabs(xhi) + fabs(y0) + fabs(y0 + Wy) + cutoff);
    const double Rp = cutoff + 2.*pad;
    /* Cells per cut-off: finer cells trim the windows closer to the disc but
     * cut them into shorter ranges; measured best at ~30 partners per disc
     * and cell (4 at tau = 0.05, where a disc holds ~125 particles; the most,
     * 8, at tau = 0.5).  A function of the particles only: same bits for any
     * thread count. */
    const double area = (xhi - xlo)*Wy;
    const double disc = area > 0. ? (double)n*M_PI*cutoff*cutoff/area : (double)n;
    const int reach = disc >= 30.*RP_CUTOFF_REACH ? RP_CUTOFF_REACH
                    : (disc >= 60. ? (int)(disc/30.) : 2);
    int gnx, gny;
    rp_dgrid_counts(n, xhi - xlo, Wy, Rp + 2.*pad, reach, &gnx, &gny);
    struct rp_dgrid g;
    if (rp_dgrid_build_cells(&g, n, wx, wy, xlo, xhi - xlo, y0, Wy, periodic, gnx, gny, Rp) != 0){
        free(w);
        return RP_CUTOFF_ENOMEM;
    }
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
    for (size_t s = 0; s < N; s++){
        const int i = g.order[s];
        X[s] = wx[i]; Y[s] = wy[i]; Z[s] = z[i]; M[s] = m[i];
        AX[s] = 0.; AY[s] = 0.; AZ[s] = 0.;
    }
    const struct rp_cutoff_work work = {
        .g = &g, .X = X, .Y = Y, .Z = Z, .M = M, .AX = AX, .AY = AY, .AZ = AZ,
        .Lyp = periodic ? Ly : 0., .half_Ly = periodic ? 0.5*Ly : INFINITY,
        .R2 = cutoff*cutoff, .eps2 = softening*softening, .G = G, .Rp = Rp, .pad = pad,
        .Lx = Lx, .slip = slip, .invLy = invLy, .face_x = 0.5*Lx - cutoff, .n = n,
        .reach = reach,
    };
    void (*columns)(const struct rp_cutoff_work*, int, int) = rp_cutoff_columns_base;
    void (*faces)(const struct rp_cutoff_work*) = rp_cutoff_faces_base;
#ifdef RP_CUTOFF_HAVE_AVX2
    if (avx2){
        columns = rp_cutoff_columns_avx2;
        faces = rp_cutoff_faces_avx2;
    }
#endif
    /* Strips half a reach wide, in three passes: twice as many strips per pass
     * as strips a reach wide in two, for the balance of the threads (a T1 box
     * of 6 R: 4 strips per pass instead of 3). */
    const int width = (reach + 1)/2, passes = (reach + width - 1)/width + 1;
    const int n_strips = (g.nx + width - 1)/width;
    const int snt = n_strips > 1 ? nt : 1;
    for (int pass = 0; pass < passes; pass++){
        #pragma omp parallel for schedule(dynamic, 1) num_threads(snt) if(snt > 1)
        for (int k = pass; k < n_strips; k += passes){
            const int c0 = k*width;
            columns(&work, c0, c0 + width < g.nx ? c0 + width : g.nx);
        }
    }
    if (periodic) faces(&work);
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
    for (size_t s = 0; s < N; s++){
        const size_t i = (size_t)g.order[s];
        acc[3*i] = AX[s];
        acc[3*i + 1] = AY[s];
        acc[3*i + 2] = AZ[s];
    }
    rp_dgrid_free(&g);
    free(w);
    return 0;
}

/* The same with the best kernel. */
int rp_gravity_cutoff_accelerations_threads(int n, const double* x, const double* y,
                                            const double* z, const double* m, int periodic,
                                            double Lx, double Ly, double slip, double cutoff,
                                            double softening, double G, double* acc,
                                            int threads){
    return rp_gravity_cutoff_accelerations_isa(n, x, y, z, m, periodic, Lx, Ly, slip, cutoff,
                                               softening, G, acc, threads, RP_CUTOFF_ISA_BEST);
}

/* The same with the default thread setting (OMP_NUM_THREADS, else one). */
int rp_gravity_cutoff_accelerations(int n, const double* x, const double* y, const double* z,
                                    const double* m, int periodic, double Lx, double Ly,
                                    double slip, double cutoff, double softening, double G,
                                    double* acc){
    return rp_gravity_cutoff_accelerations_threads(n, x, y, z, m, periodic, Lx, Ly, slip,
                                                   cutoff, softening, G, acc, 0);
}

/* ------------------------------------------------------------ refresh --- */

static int rp_gravity_reserve(struct rp_gravity* g, size_t N){
    if (g->N_allocated >= N) return 0;
    double* a = realloc(g->acc, 3*N*sizeof(double));
    if (a) g->acc = a;
    double* s = realloc(g->saved, 3*N*sizeof(double));
    if (s) g->saved = s;
    double* q = realloc(g->xyzm, 4*N*sizeof(double));
    if (q) g->xyzm = q;
    if (!a || !s || !q) return -1;
    g->N_allocated = N;
    return 0;
}

/* REBOUND's own module: let it alone overwrite the accelerations. */
static void rp_gravity_refresh_rebound(struct reb_simulation* r, struct rp_gravity* g,
                                       struct reb_particle* ps, size_t N){
    for (size_t i = 0; i < N; i++){
        g->saved[3*i] = ps[i].ax; g->saved[3*i+1] = ps[i].ay; g->saved[3*i+2] = ps[i].az;
    }
    void (*forces)(struct reb_simulation* const) = r->additional_forces;
    const int gravity = r->gravity;
    r->additional_forces = NULL;
    r->gravity = g->module;
    reb_simulation_update_acceleration(r);
    r->gravity = gravity;
    r->additional_forces = forces;
    for (size_t i = 0; i < N; i++){
        g->acc[3*i] = ps[i].ax; g->acc[3*i+1] = ps[i].ay; g->acc[3*i+2] = ps[i].az;
        ps[i].ax = g->saved[3*i]; ps[i].ay = g->saved[3*i+1]; ps[i].az = g->saved[3*i+2];
    }
}

/* The cut-off module at r->t.  Returns 0, or -1 after reporting an error. */
static int rp_gravity_refresh_cutoff(struct reb_simulation* r, struct rp_gravity* g,
                                     const struct reb_particle* ps, size_t N){
    struct rp_box box;
    if (rp_box_of_simulation(r, &box) != 0){
        rp_fail(r, "ringplug: the cut-off gravity needs boundary 'none', 'open', "
                   "'periodic' or 'shear' with a finite box.");
        return -1;
    }
    if (box.periodic_xy && !(box.Lx >= 2.*g->cutoff && box.Ly >= 2.*g->cutoff)){
        rp_fail(r, "ringplug: the gravity cut-off is larger than half the box "
                   "(the minimum-image convention needs cutoff <= Lx/2, Ly/2).");
        return -1;
    }
    if (N > (size_t)INT32_MAX){
        rp_fail(r, "ringplug: too many particles for the cut-off gravity.");
        return -1;
    }
    double* q = g->xyzm;
    const int nt = rp_threads_for(g->threads, N);
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
    for (size_t i = 0; i < N; i++){
        q[i] = ps[i].x; q[N + i] = ps[i].y; q[2*N + i] = ps[i].z; q[3*N + i] = ps[i].m;
    }
    const int err = rp_gravity_cutoff_accelerations_threads((int)N, q, q + N, q + 2*N, q + 3*N,
                                                            box.periodic_xy, box.Lx, box.Ly,
                                                            box.sheared ? box.slip : 0., g->cutoff,
                                                            g->softening, r->G, g->acc, g->threads);
    if (err == RP_CUTOFF_ENOMEM){
        rp_fail(r, "ringplug: out of memory in the cut-off gravity.");
        return -1;
    }
    if (err){
        rp_fail(r, "ringplug: the cut-off gravity got a non-finite or runaway particle "
                   "position or a non-finite mass or G.");
        return -1;
    }
    return 0;
}

static int rp_gravity_refresh(struct reb_simulation* r, struct rp_gravity* g,
                              struct reb_particle* ps, size_t N){
    if (rp_gravity_reserve(g, N) != 0){
        rp_fail(r, "ringplug: out of memory in the gravity cache.");
        return -1;
    }
    if (g->module == RP_GRAVITY_CUTOFF){
        if (rp_gravity_refresh_cutoff(r, g, ps, N) != 0) return -1;
    }else{
        rp_gravity_refresh_rebound(r, g, ps, N);
    }
    g->N_cache = N;
    g->refreshed_at = r->steps_done;
    g->refreshes++;
    return 0;
}

static void rp_gravity_update(struct reb_simulation* const r, struct rebx_force* const force,
                              struct reb_particle* const ps, const int N_int){
    struct rp_gravity* g = rp_force_state(r, force);
    const size_t N = (size_t)N_int;
    if (g == NULL) return;
    if (g->added){   /* ghill's first loop added the cache (rp_gravity_cache_for_step) */
        g->added = 0;
        if (g->added_step == r->steps_done && g->N_cache == N) return;
    }
    const int due = (r->steps_done % g->every == 0) && g->refreshed_at != r->steps_done;
    if (due || g->N_cache != N || g->refreshed_at == RP_NEVER){
        if (rp_gravity_refresh(r, g, ps, N) != 0) return;   /* reported by rp_fail */
    }
    if (g->N_cache != N) return;   /* a failed refresh: nothing valid to add */
    const double* a = g->acc;
    const int nt = rp_threads_for(g->threads, N);
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
    for (size_t i = 0; i < N; i++){
        ps[i].ax += a[3*i];
        ps[i].ay += a[3*i+1];
        ps[i].az += a[3*i+2];
    }
}

static struct rp_gravity* rp_gravity_new(struct rebx_extras* rebx, struct rebx_force* force,
                                         int module, uint64_t every){
    struct rp_gravity* g = calloc(1, sizeof(*g));
    if (g == NULL) return NULL;
    g->head.free_state = rp_gravity_free;
    g->module = module;
    g->every = every;
    g->refreshed_at = RP_NEVER;
    if (rp_force_setup(rebx, force, &g->head, rp_gravity_update, 0) != 0){
        free(g);
        return NULL;
    }
    return g;
}

/* Turn a REBOUNDx force into the refreshed self-gravity of one of REBOUND's
 * modules; NULL on failure. */
struct rp_gravity* rp_gravity_setup(struct rebx_extras* rebx, struct rebx_force* force,
                                    int module, uint64_t every){
    if (every < 1 || (module != REB_GRAVITY_TREE && module != REB_GRAVITY_BASIC)) return NULL;
    return rp_gravity_new(rebx, force, module, every);
}

/* Turn a REBOUNDx force into the refreshed cut-off gravity (cutoff and
 * softening in m); NULL on failure or arguments out of range. */
struct rp_gravity* rp_gravity_cutoff_setup(struct rebx_extras* rebx, struct rebx_force* force,
                                           uint64_t every, double cutoff, double softening){
    if (every < 1 || !(cutoff > 0.) || !isfinite(cutoff) || !(softening >= 0.)
            || !isfinite(softening)) return NULL;
    struct rp_gravity* g = rp_gravity_new(rebx, force, RP_GRAVITY_CUTOFF, every);
    if (g == NULL) return NULL;
    g->cutoff = cutoff;
    g->softening = softening;
    return g;
}

/* The cached accelerations (3 per particle) if f is a gravity force whose update
 * in this step would only add them (no refresh due), else NULL: ghill's first
 * loop may then add them itself (contact_copy.h), and calls
 * rp_gravity_cache_added so that the update does not add them again. */
const double* rp_gravity_cache_for_step(struct reb_simulation* r, struct rebx_force* f){
    if (f == NULL || f->update_accelerations != rp_gravity_update) return NULL;
    const struct rp_gravity* g = rp_force_state(r, f);
    const size_t N = r->N > 0 ? (size_t)r->N : 0;
    if (g == NULL || g->refreshed_at == RP_NEVER || g->N_cache != N) return NULL;
    if (r->steps_done % g->every == 0 && g->refreshed_at != r->steps_done) return NULL;
    return g->acc;
}

void rp_gravity_cache_added(struct reb_simulation* r, struct rebx_force* f){
    if (f == NULL || f->update_accelerations != rp_gravity_update) return;
    struct rp_gravity* g = rp_force_state(r, f);
    if (g == NULL) return;
    g->added = 1;
    g->added_step = r->steps_done;
}

int* rp_gravity_threads_slot(struct reb_simulation* r, struct rebx_force* f){
    if (f->update_accelerations != rp_gravity_update) return NULL;
    struct rp_gravity* g = rp_force_state(r, f);
    return g ? &g->threads : NULL;
}

/* For order.c: move the cached accelerations to the new particle order
 * (old_of_new[k]: old index of the particle now at k).  -1 if f is not a
 * gravity force or on no memory (the cache is then dropped: refreshed next). */
int rp_gravity_permute_force(struct reb_simulation* r, struct rebx_force* f,
                             const uint32_t* old_of_new, size_t N){
    if (f->update_accelerations != rp_gravity_update) return -1;
    struct rp_gravity* g = rp_force_state(r, f);
    if (g == NULL || g->N_cache != N) return -1;
    double* a = malloc(3*N*sizeof(*a));
    if (a == NULL){
        g->refreshed_at = RP_NEVER;
        return -1;
    }
    for (size_t k = 0; k < N; k++){
        const double* q = g->acc + 3*(size_t)old_of_new[k];
        a[3*k] = q[0]; a[3*k + 1] = q[1]; a[3*k + 2] = q[2];
    }
    memcpy(g->acc, a, 3*N*sizeof(*a));
    free(a);
    return 0;
}

int64_t rp_gravity_refreshes(const struct rp_gravity* g){
    return g->refreshes;
}
