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
 *       nothing extra; each pair is visited once by a symmetric stencil.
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

/* Status codes of rp_gravity_cutoff_accelerations. */
#define RP_CUTOFF_ENOMEM (-1)
#define RP_CUTOFF_EBADARG (-2)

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

/* Scratch of rp_cutoff_range: G/d^3 times the separation, per partner. */
#define RP_CUTOFF_CHUNK 256

/* Add the pairs between the query particle k (position q, mass mk, its
 * acceleration in ak) and the particles in slots [lo, hi) of the sorted
 * arrays: the same force with opposite signs on both members.  Ly is the y
 * period (0 and half_Ly = inf when y is not periodic).  The first loop has no
 * branch and no reduction, so it vectorises (the square roots and divisions
 * are the cost); the sums for k follow in a second, cheap loop, in a fixed
 * order (results do not depend on the vector width). */
static inline void rp_cutoff_range(int lo, int hi,
                                   const double* restrict X, const double* restrict Y,
                                   const double* restrict Z, const double* restrict M,
                                   double* restrict AX, double* restrict AY, double* restrict AZ,
                                   double qx, double qy, double qz, double mk,
                                   double Ly, double half_Ly, double R2, double eps2, double G,
                                   double* ak){
    double T[3][RP_CUTOFF_CHUNK];
    double ax = 0., ay = 0., az = 0.;
    for (int b0 = lo; b0 < hi; b0 += RP_CUTOFF_CHUNK){
        const int n = (hi - b0 < RP_CUTOFF_CHUNK) ? hi - b0 : RP_CUTOFF_CHUNK;
        const double* restrict Xb = X + b0;
        const double* restrict Yb = Y + b0;
        const double* restrict Zb = Z + b0;
        double* restrict AXb = AX + b0;
        double* restrict AYb = AY + b0;
        double* restrict AZb = AZ + b0;
        double* restrict tx = T[0];
        double* restrict ty = T[1];
        double* restrict tz = T[2];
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
            tx[b] = q*dx;
            ty[b] = q*dy;
            tz[b] = q*dz;
            AXb[b] -= mk*tx[b];
            AYb[b] -= mk*ty[b];
            AZb[b] -= mk*tz[b];
        }
        const double* restrict Mb = M + b0;
        for (int b = 0; b < n; b++){
            ax += Mb[b]*tx[b];
            ay += Mb[b]*ty[b];
            az += Mb[b]*tz[b];
        }
    }
    ak[0] += ax;
    ak[1] += ay;
    ak[2] += az;
}

/* Slot ranges [lo, hi) of the stencil cells of a query point, consecutive
 * cells merged.  With `own_cell` >= 0 (the query's own copy of the box) only
 * cells after own_cell, and in own_cell the slots after own_slot, are kept:
 * the stencil being symmetric, each pair is then visited once, from the member
 * in the lower cell (lower slot within a cell). */
static int rp_cutoff_ranges(const struct rp_dgrid* g, double qx, double qy,
                            int own_cell, int own_slot, int* lo, int* hi){
    int cells[RP_DGRID_STENCIL];
    const int nc = rp_dgrid_cells_near(g, qx, qy, cells);
    int nr = 0;
    for (int i = 0; i < nc; i++){
        const int c = cells[i];
        if (own_cell >= 0 && c < own_cell) continue;
        const int l = (c == own_cell) ? own_slot + 1 : g->start[c];
        const int h = g->start[c + 1];
        if (l >= h) continue;
        if (nr > 0 && hi[nr - 1] == l){
            hi[nr - 1] = h;
        }else{
            lo[nr] = l;
            hi[nr] = h;
            nr++;
        }
    }
    return nr;
}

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
 * Returns 0, RP_CUTOFF_EBADARG (arguments out of range, non-finite positions)
 * or RP_CUTOFF_ENOMEM.  Cost O(n + pairs within the stencils).
 */
/* The queries of x columns [c0, c1) of the grid, pairs inside the box and
 * through the y faces (each pair from its member in the lower cell). */
static void rp_cutoff_columns(const struct rp_dgrid* g, int c0, int c1,
                              const double* X, const double* Y, const double* Z,
                              const double* M, double* AX, double* AY, double* AZ,
                              double Lyp, double half_Ly, double R2, double eps2, double G){
    int lo[RP_DGRID_STENCIL], hi[RP_DGRID_STENCIL];
    for (int c = c0*g->ny; c < c1*g->ny; c++){
        for (int a = g->start[c]; a < g->start[c + 1]; a++){
            double ak[3] = {0., 0., 0.};
            const int nr = rp_cutoff_ranges(g, X[a], Y[a], c, a, lo, hi);
            for (int r = 0; r < nr; r++){
                rp_cutoff_range(lo[r], hi[r], X, Y, Z, M, AX, AY, AZ, X[a], Y[a], Z[a], M[a],
                                Lyp, half_Ly, R2, eps2, G, ak);
            }
            AX[a] += ak[0];
            AY[a] += ak[1];
            AZ[a] += ak[2];
        }
    }
}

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
 * threads: the thread setting (threads.h).  Returns 0, RP_CUTOFF_EBADARG
 * (arguments out of range, non-finite positions) or RP_CUTOFF_ENOMEM.  Cost
 * O(n + pairs within the stencils).
 *
 * Threads: a query writes to its partners, which lie in its own and the next
 * two x columns of the grid.  Strips of two columns are therefore swept in
 * two passes, even strips then odd ones, each strip by one thread in slot
 * order: strips of one pass write disjoint particles, and every sum is taken
 * in an order fixed by the grid alone, so any thread count gives the same
 * bits.  The queries through the x faces follow in one serial pass.
 */
int rp_gravity_cutoff_accelerations_threads(int n, const double* x, const double* y,
                                            const double* z, const double* m, int periodic,
                                            double Lx, double Ly, double slip, double cutoff,
                                            double softening, double G, double* acc,
                                            int threads){
    if (n < 0 || !(cutoff > 0.) || !isfinite(cutoff) || !(softening >= 0.)
            || !isfinite(softening) || !isfinite(G)) return RP_CUTOFF_EBADARG;
    if (periodic && !(isfinite(Lx) && isfinite(Ly) && isfinite(slip)
                      && Lx >= 2.*cutoff && Ly >= 2.*cutoff)) return RP_CUTOFF_EBADARG;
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
     * y: the period, or the extent without images. */
    struct rp_dgrid g;
    const int err = periodic
        ? rp_dgrid_build_rect(&g, n, wx, wy, xlo, xhi - xlo, -0.5*Ly, Ly, 1, cutoff)
        : rp_dgrid_build_rect(&g, n, wx, wy, xlo, xhi - xlo, ylo, yhi - ylo, 0, cutoff);
    if (err){
        free(w);
        return RP_CUTOFF_ENOMEM;
    }
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
    for (size_t s = 0; s < N; s++){
        const int i = g.order[s];
        X[s] = wx[i]; Y[s] = wy[i]; Z[s] = z[i]; M[s] = m[i];
        AX[s] = 0.; AY[s] = 0.; AZ[s] = 0.;
    }
    const double R2 = cutoff*cutoff, eps2 = softening*softening;
    const double Lyp = periodic ? Ly : 0., half_Ly = periodic ? 0.5*Ly : INFINITY;
    /* Two columns per strip: a query reaches RP_DGRID_REACH = 2 columns on. */
    const int n_strips = (g.nx + 1)/2;
    const int snt = n_strips > 1 ? nt : 1;
    for (int pass = 0; pass < 2; pass++){
        #pragma omp parallel for schedule(dynamic, 1) num_threads(snt) if(snt > 1)
        for (int k = pass; k < n_strips; k += 2){
            const int c1 = 2*k + 2 < g.nx ? 2*k + 2 : g.nx;
            rp_cutoff_columns(&g, 2*k, c1, X, Y, Z, M, AX, AY, AZ, Lyp, half_Ly, R2, eps2, G);
        }
    }
    /* Pairs through the x faces, visited from the member near the +x face
     * only: its image in the -x copy of the box is at x - Lx, y - slip.
     * (Lx >= 2R: no pair is near through both copies.) */
    if (periodic){
        int lo[RP_DGRID_STENCIL], hi[RP_DGRID_STENCIL];
        const int ncell = g.nx*g.ny;
        for (int c = 0; c < ncell; c++){
            for (int a = g.start[c]; a < g.start[c + 1]; a++){
                if (!(X[a] > 0.5*Lx - cutoff)) continue;
                double ak[3] = {0., 0., 0.};
                const double qx = X[a] - Lx;
                double qy = Y[a] - slip;
                qy -= Ly*rp_nearest(qy*invLy);
                const int nr = rp_cutoff_ranges(&g, qx, qy, -1, -1, lo, hi);
                for (int r = 0; r < nr; r++){
                    rp_cutoff_range(lo[r], hi[r], X, Y, Z, M, AX, AY, AZ, qx, qy, Z[a], M[a],
                                    Lyp, half_Ly, R2, eps2, G, ak);
                }
                AX[a] += ak[0];
                AY[a] += ak[1];
                AZ[a] += ak[2];
            }
        }
    }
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
