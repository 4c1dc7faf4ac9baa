/**
 * grid.c: the neighbour grid over the (sheared) periodic box.
 *
 * Cells are columns in x and y, at least one interaction range wide; only
 * occupied columns exist, so a build costs O(N) whatever the box area (a T2
 * box is 90% empty).  Within a column the bodies are sorted by z, and two
 * columns are compared through a sliding z window of one range, so a thick
 * layer costs no more than a thin one of the same volume density, while a
 * ring's thin layer needs only five column visits per occupied column (a 3D
 * cell grid needs fourteen).
 *
 * A build is a stable radix sort of the bodies by their column coordinates
 * (y, then x: the occupied columns come out in (x, y) order, grouped in rows
 * of equal x), a sort by z within each column, and a half-stencil sweep over
 * the occupied columns: each unordered pair of neighbouring columns is visited
 * once, so each pair of bodies is found once.  The sorted columns make the
 * sweep's neighbours the next column and a walk along the next row, with no
 * lookups (at ring densities a column holds about one body, and a hashed
 * lookup per neighbour cost more than the rest of the build).  Threads:
 * contiguous ranges of bodies for the sort (per-thread counts, offsets summed
 * in a fixed order, each thread moving its own range in order: exactly where
 * the serial sort puts it) and of columns for the z sort and the sweep (each
 * thread into its own pair buffer, joined in thread order): the same pairs in
 * the same order for any thread count.
 *
 * Periodic sides are divided into a whole number of columns, so the y
 * neighbours of a border column are the columns at the other border, and the
 * z window wraps at +-Lz/2.  The +x neighbours of the last x column are the
 * first column's image, displaced in y by the slip s: a column there touches
 * the images of four columns of the first x column (three when s is a whole
 * number of columns), found from s at this time.  Hence at least three columns
 * per periodic side (four along a sheared y) and Lz >= 3 ranges: fewer would
 * let the stencil or the z window reach a pair twice.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "grid.h"
#include "threads.h"

/* Radix digits of the column sort: 12 bits, 4096 buckets (one pass per axis
 * up to 4096 columns along it: 1e6 bodies at tau0 = 0.05 in a square box). */
#define RP_RADIX_BITS 12
#define RP_RADIX (1u << RP_RADIX_BITS)

#define RP_GRID_NONE UINT32_MAX

/* Column coordinates stay below this in magnitude (32-bit sort keys). */
#define RP_KEY_MAX 1073741824.

int rp_box_of_simulation(const struct reb_simulation* r, struct rp_box* b){
    memset(b, 0, sizeof(*b));
    b->boundary = r->boundary;
    b->Lx = r->root_size*(double)r->N_root_x;
    b->Ly = r->root_size*(double)r->N_root_y;
    b->Lz = r->root_size*(double)r->N_root_z;
    switch (r->boundary){
        case REB_BOUNDARY_NONE:
        case REB_BOUNDARY_OPEN:
            return 0;
        case REB_BOUNDARY_PERIODIC:
        case REB_BOUNDARY_SHEAR:
            break;
        default:
            return -1;
    }
    if (!(isfinite(b->Lx) && isfinite(b->Ly) && isfinite(b->Lz))) return -1;
    if (!(b->Lx > 0. && b->Ly > 0. && b->Lz > 0.)) return -1;
    b->periodic_xy = 1;
    b->periodic_z = 1;
    b->invLx = 1./b->Lx;
    b->invLy = 1./b->Ly;
    b->invLz = 1./b->Lz;
    b->hx = 0.5*b->Lx;
    b->hy = 0.5*b->Ly;
    b->hz = 0.5*b->Lz;
    if (r->boundary == REB_BOUNDARY_SHEAR){
        b->sheared = 1;
        /* REBOUND's Keplerian rate 1.5 OMEGA is -Psi (ringplug.attach sets
         * OMEGA = -2 Psi/3); its +x ghost box moves at vy = -1.5 OMEGA Lx. */
        b->Psi = -1.5*r->OMEGA;
        b->dvy = b->Psi*b->Lx;
        if (!isfinite(b->dvy)) return -1;
        double s = fmod(b->dvy*r->t, b->Ly);          /* in (-Ly, Ly) */
        if (s >= 0.5*b->Ly) s -= b->Ly;
        else if (s < -0.5*b->Ly) s += b->Ly;
        b->slip = s;
        if (!isfinite(s)) return -1;
    }
    return 0;
}

/* The largest t <= min(L/2, RP_POS_MAX) with t*invL < 0.5 in double: for |x| < t,
 * |x*invL| <= t*invL < 0.5 (rounding is monotone), so rp_box_wrap's
 * nearest integer is +0.0.  Starts at L/2 and steps down an ulp at a time: a
 * couple of steps at most, invL being 1/L rounded.  0 (every body takes the
 * full path) if that fails. */
static double rp_inner_half(double L, double invL){
    double t = 0.5*L < RP_POS_MAX ? 0.5*L : RP_POS_MAX;
    for (int k = 0; k < 64; k++){
        if (t*invL < 0.5) return t;
        t = nextafter(t, 0.);
    }
    return 0.;
}

void rp_box_inner(const struct rp_box* b, double in[3]){
    if (!b->periodic_xy){
        in[0] = in[1] = in[2] = RP_POS_MAX;
        return;
    }
    in[0] = rp_inner_half(b->Lx, b->invLx);
    in[1] = rp_inner_half(b->Ly, b->invLy);
    in[2] = b->periodic_z ? rp_inner_half(b->Lz, b->invLz) : RP_POS_MAX;
}

double rp_grid_min_side(double range, int along_y_sheared){
    return (along_y_sheared ? 4. : 3.)*range;
}

void rp_grid_free(struct rp_grid* g){
    free(g->elem[0]);
    free(g->elem[1]);
    free(g->order);
    free(g->zs);
    free(g->zi);
    free(g->cell_key);
    free(g->cell_start);
    free(g->row_start);
    free(g->hist);
    for (int t = 0; t < RP_GRID_MAX_THREADS; t++) free(g->part[t]);
    memset(g, 0, sizeof(*g));
}

static int rp_grid_reserve(struct rp_grid* g, size_t N, int team){
    if (g->cap_bodies < N){
        struct rp_grid_elem* e0 = realloc(g->elem[0], N*sizeof(*e0));
        if (e0) g->elem[0] = e0;
        struct rp_grid_elem* e1 = realloc(g->elem[1], N*sizeof(*e1));
        if (e1) g->elem[1] = e1;
        uint32_t* o = realloc(g->order, N*sizeof(*o));
        if (o) g->order = o;
        double* z = realloc(g->zs, N*sizeof(*z));
        if (z) g->zs = z;
        double* zi = realloc(g->zi, N*sizeof(*zi));
        if (zi) g->zi = zi;
        if (!e0 || !e1 || !o || !z || !zi) return RP_GRID_NOMEM;
        g->cap_bodies = N;
    }
    if (g->cap_cells < N){
        int32_t* k = realloc(g->cell_key, 2*N*sizeof(*k));
        if (k) g->cell_key = k;
        uint32_t* s = realloc(g->cell_start, (N + 1)*sizeof(*s));
        if (s) g->cell_start = s;
        uint32_t* w = realloc(g->row_start, (N + 1)*sizeof(*w));
        if (w) g->row_start = w;
        if (!k || !s || !w) return RP_GRID_NOMEM;
        g->cap_cells = N;
    }
    /* a radix histogram and 2 counts per thread */
    const size_t H = (size_t)team*(RP_RADIX + 2);
    if (g->cap_hist < H){
        uint32_t* h = realloc(g->hist, H*sizeof(*h));
        if (!h) return RP_GRID_NOMEM;
        g->hist = h;
        g->cap_hist = H;
    }
    return RP_GRID_OK;
}

/* One horizontal axis of the grid. */
struct rp_axis {
    int periodic;
    int64_t n;       /* columns along a periodic side */
    double inv_h;    /* 1/column width (1/m) */
    double half_L;
};

static int rp_axis_make(struct rp_axis* a, int periodic, double L, double range, int min_cells){
    a->periodic = periodic;
    if (periodic){
        double n = floor(L/range);
        if (!(n >= (double)min_cells)) return RP_GRID_BOX_TOO_SMALL;
        if (n > 1e9) n = 1e9;   /* wider columns than needed change nothing but speed */
        a->n = (int64_t)n;
        a->inv_h = (double)a->n/L;
        a->half_L = 0.5*L;
    }else{
        a->n = 0;
        a->inv_h = 1./range;
        a->half_L = 0.;
    }
    return RP_GRID_OK;
}

/* Column coordinate of a wrapped position. */
static inline int64_t rp_axis_cell(const struct rp_axis* a, double x){
    if (a->periodic){
        int64_t i = (int64_t)((x + a->half_L)*a->inv_h);   /* >= 0 up to round-off */
        if (i < 0) i = 0;
        if (i >= a->n) i = a->n - 1;
        return i;
    }
    return rp_floor(x*a->inv_h);
}

/* Wrap any column coordinate (crossing the sheared x face only). */
static inline int64_t rp_axis_wrap(const struct rp_axis* a, int64_t i){
    if (!a->periodic) return i;
    i %= a->n;
    return i < 0 ? i + a->n : i;
}

struct rp_pairbuf {
    struct rp_pair** pairs;
    size_t* cap;
    size_t n;
};

static int rp_pairbuf_grow(struct rp_pairbuf* pb){
    size_t c = *pb->cap ? 2*(*pb->cap) : 1024;
    struct rp_pair* p = realloc(*pb->pairs, c*sizeof(*p));
    if (!p) return RP_GRID_NOMEM;
    *pb->pairs = p;
    *pb->cap = c;
    return RP_GRID_OK;
}

/* Keep the pair if the nearest images are within r_i + r_j + skin. */
static inline int rp_try(struct rp_pairbuf* pb, const struct rp_box* box, const struct rp_body* b,
                         uint32_t i, uint32_t j, double skin){
    double dx, dy, dz, dvy;
    rp_box_separation(box, &b[i], &b[j], &dx, &dy, &dz, &dvy);
    const double reach = b[i].r + b[j].r + skin;
    if (dx*dx + dy*dy + dz*dz >= reach*reach) return RP_GRID_OK;
    if (pb->n == *pb->cap && rp_pairbuf_grow(pb)) return RP_GRID_NOMEM;
    (*pb->pairs)[pb->n++] = (i < j) ? (struct rp_pair){i, j} : (struct rp_pair){j, i};
    return RP_GRID_OK;
}

/* Pairs between two different columns: a sliding z window of one range, and
 * its wrap across z = +-Lz/2 if z is periodic. */
static int rp_column_pairs(const struct rp_grid* g, const struct rp_box* box, const struct rp_body* b,
                           uint32_t ca, uint32_t cb, double range, double skin,
                           struct rp_pairbuf* pb){
    const uint32_t b0 = g->cell_start[cb], b1 = g->cell_start[cb + 1];
    const double* zs = g->zs;
    const double hz = 0.5*box->Lz;
    uint32_t lo = b0;
    for (uint32_t sa = g->cell_start[ca]; sa < g->cell_start[ca + 1]; sa++){
        const uint32_t i = g->order[sa];
        const double za = zs[sa];
        while (lo < b1 && zs[lo] < za - range) lo++;
        for (uint32_t sb = lo; sb < b1 && zs[sb] <= za + range; sb++){
            if (rp_try(pb, box, b, i, g->order[sb], skin)) return RP_GRID_NOMEM;
        }
        if (box->periodic_z){
            if (za + range > hz){
                for (uint32_t sb = b0; sb < b1 && zs[sb] + box->Lz <= za + range; sb++){
                    if (rp_try(pb, box, b, i, g->order[sb], skin)) return RP_GRID_NOMEM;
                }
            }
            if (za - range < -hz){
                for (uint32_t sb = b1; sb > b0 && zs[sb - 1] - box->Lz >= za - range; sb--){
                    if (rp_try(pb, box, b, i, g->order[sb - 1], skin)) return RP_GRID_NOMEM;
                }
            }
        }
    }
    return RP_GRID_OK;
}

/* Pairs within one column: forward in z, and (z periodic) from the bottom of
 * the column to the images of its top, so each pair is found once. */
static int rp_self_pairs(const struct rp_grid* g, const struct rp_box* box, const struct rp_body* b,
                         uint32_t c, double range, double skin, struct rp_pairbuf* pb){
    const uint32_t s0 = g->cell_start[c], s1 = g->cell_start[c + 1];
    const double* zs = g->zs;
    for (uint32_t sa = s0; sa < s1; sa++){
        const uint32_t i = g->order[sa];
        const double za = zs[sa];
        for (uint32_t sb = sa + 1; sb < s1 && zs[sb] <= za + range; sb++){
            if (rp_try(pb, box, b, i, g->order[sb], skin)) return RP_GRID_NOMEM;
        }
        if (box->periodic_z && za - range < -0.5*box->Lz){
            for (uint32_t sb = s1; sb > sa + 1 && zs[sb - 1] - box->Lz >= za - range; sb--){
                if (rp_try(pb, box, b, i, g->order[sb - 1], skin)) return RP_GRID_NOMEM;
            }
        }
    }
    return RP_GRID_OK;
}

/* Sort slots s0..s1-1 of (zs, order) by z: insertion sort, fine for the few
 * bodies of a ring column; heap sort past that, so a dense thick column is
 * O(k log k). */
static void rp_sift(double* z, uint32_t* o, size_t root, size_t n){
    for (;;){
        size_t child = 2*root + 1;
        if (child >= n) return;
        if (child + 1 < n && z[child + 1] > z[child]) child++;
        if (!(z[child] > z[root])) return;
        const double tz = z[root]; z[root] = z[child]; z[child] = tz;
        const uint32_t to = o[root]; o[root] = o[child]; o[child] = to;
        root = child;
    }
}

static void rp_sort_by_z(double* z, uint32_t* o, size_t n){
    if (n < 24){
        for (size_t a = 1; a < n; a++){
            const double vz = z[a];
            const uint32_t vo = o[a];
            size_t b = a;
            while (b > 0 && z[b - 1] > vz){
                z[b] = z[b - 1];
                o[b] = o[b - 1];
                b--;
            }
            z[b] = vz;
            o[b] = vo;
        }
        return;
    }
    for (size_t r = n/2; r-- > 0;) rp_sift(z, o, r, n);
    for (size_t end = n - 1; end > 0; end--){
        const double tz = z[0]; z[0] = z[end]; z[end] = tz;
        const uint32_t to = o[0]; o[0] = o[end]; o[end] = to;
        rp_sift(z, o, 0, end);
    }
}

/* First column in [lo, hi) of one row whose y coordinate is >= iy. */
static inline uint32_t rp_row_lower(const int32_t* key, uint32_t lo, uint32_t hi, int64_t iy){
    while (lo < hi){
        const uint32_t m = lo + (hi - lo)/2;
        if (key[2*(size_t)m + 1] < iy) lo = m + 1;
        else hi = m;
    }
    return lo;
}

/* The half-stencil sweep of columns [c0, c1): itself, (0, +1), (+1, -1..1);
 * pairs appended to pb.  Columns are in (x, y) order, so (0, +1) is the next
 * column and the (+1, .) ones are a walk along the next row.  Returns
 * RP_GRID_OK or RP_GRID_NOMEM. */
static int rp_grid_sweep(const struct rp_grid* g, uint32_t n_rows, const struct rp_box* box,
                         const struct rp_body* b, const struct rp_axis* ax_,
                         const struct rp_axis* ay_, uint32_t c0, uint32_t c1, double range,
                         double skin, struct rp_pairbuf* pb_){
    if (c0 >= c1) return RP_GRID_OK;
    const struct rp_axis ax = *ax_, ay = *ay_;
    struct rp_pairbuf pb = *pb_;
    const double f_slip = box->sheared ? box->slip*ay.inv_h : 0.;
    const int32_t* key = g->cell_key;
    const uint32_t* row = g->row_start;
    /* the row of c0: the last row starting at or before it */
    uint32_t r = 0, hi = n_rows;
    while (hi - r > 1){
        const uint32_t m = r + (hi - r)/2;
        if (row[m] <= c0) r = m;
        else hi = m;
    }
    for (uint32_t c = c0; c < c1; r++){
        const uint32_t rs = row[r], re = row[r + 1];
        const int64_t ix = key[2*(size_t)rs];
        /* the +x row: the next one if it is at ix + 1; across the x face, the first */
        uint32_t ns = 0, ne = 0;
        const int face = ax.periodic && ix == ax.n - 1;
        if (face){
            if (key[0] == 0){ ns = row[0]; ne = row[1]; }
        }else if (r + 1 < n_rows && key[2*(size_t)row[r + 1]] == ix + 1){
            ns = row[r + 1]; ne = row[r + 2];
        }
        uint32_t q = ns;   /* first column of the +x row at y >= iy - 1 */
        const uint32_t end = re < c1 ? re : c1;
        for (; c < end; c++){
            const int64_t iy = key[2*(size_t)c + 1];
            if (rp_self_pairs(g, box, b, c, range, skin, &pb)) return RP_GRID_NOMEM;
            /* the neighbours: at most 1 + 4 (the x face) or 1 + 3 */
            uint32_t nbs[5];
            int n_nb = 0;
            if (c + 1 < re && key[2*(size_t)(c + 1) + 1] == iy + 1) nbs[n_nb++] = c + 1;
            else if (ay.periodic && iy == ay.n - 1 && key[2*(size_t)rs + 1] == 0) nbs[n_nb++] = rs;
            if (ns < ne && face){
                /* Columns iy' of the first x column whose image, spanning
                 * (iy' + f, iy' + 1 + f) in column units, meets (iy - 1, iy + 2). */
                const int64_t y_lo = rp_floor((double)iy - 2. - f_slip) + 1;
                const int64_t y_hi = -rp_floor(-((double)iy + 2. - f_slip)) - 1;
                for (int64_t jy = y_lo; jy <= y_hi && n_nb < 5; jy++){
                    const int64_t wy = rp_axis_wrap(&ay, jy);
                    const uint32_t k = rp_row_lower(key, ns, ne, wy);
                    if (k < ne && key[2*(size_t)k + 1] == wy) nbs[n_nb++] = k;
                }
            }else if (ns < ne){
                while (q < ne && key[2*(size_t)q + 1] < iy - 1) q++;
                for (uint32_t k = q; k < ne && key[2*(size_t)k + 1] <= iy + 1; k++) nbs[n_nb++] = k;
                /* the y wrap: iy - 1 = -1 is ny - 1, iy + 1 = ny is 0 */
                if (ay.periodic && iy == 0 && key[2*(size_t)(ne - 1) + 1] == ay.n - 1) nbs[n_nb++] = ne - 1;
                else if (ay.periodic && iy == ay.n - 1 && key[2*(size_t)ns + 1] == 0) nbs[n_nb++] = ns;
            }
            for (int k = 0; k < n_nb; k++){
                if (rp_column_pairs(g, box, b, c, nbs[k], range, skin, &pb)) return RP_GRID_NOMEM;
            }
        }
    }
    pb_->n = pb.n;
    return RP_GRID_OK;
}

/* Items [*lo, *hi) of n for thread t of team (the first n % team one more). */
static inline void rp_split(size_t n, int t, int team, size_t* lo, size_t* hi){
    const size_t q = n/(size_t)team, rem = n%(size_t)team, k = (size_t)t;
    *lo = k*q + (k < rem ? k : rem);
    *hi = *lo + q + (k < rem ? 1u : 0u);
}

/* What the threads of one build share. */
struct rp_build {
    struct rp_grid* g;
    const struct rp_box* box;
    const struct rp_body* b;
    size_t N;
    struct rp_axis ax, ay;
    double range, skin;
    struct rp_pair** pairs;   /* thread 0's buffer: the caller's */
    size_t* cap;
    int err;
    int32_t kmin[RP_GRID_MAX_THREADS][2], kmax[RP_GRID_MAX_THREADS][2];
    int t_err[RP_GRID_MAX_THREADS];
    double t_far[RP_GRID_MAX_THREADS];
    size_t part_n[RP_GRID_MAX_THREADS];
    int again;
    int32_t xmin, ymin;
    int passes_y, passes_x;
    uint32_t n_cells, n_rows;
    const struct rp_grid_elem* sorted;
};

static inline uint32_t rp_digit(const struct rp_build* B, const struct rp_grid_elem* e, int pass){
    const uint32_t k = pass < B->passes_y ? (uint32_t)e->ky - (uint32_t)B->ymin
                                          : (uint32_t)e->kx - (uint32_t)B->xmin;
    const int shift = RP_RADIX_BITS*(pass < B->passes_y ? pass : pass - B->passes_y);
    return (uint32_t)(k >> shift) & (RP_RADIX - 1);
}

static int rp_passes(uint32_t span){
    int bits = 0;
    while (span){ bits++; span >>= 1; }
    return (bits + RP_RADIX_BITS - 1)/RP_RADIX_BITS;
}

/* One thread's part of a build (t of team; team 1: the whole build, no
 * OpenMP).  Every thread meets every barrier, so an error is acted on only
 * after one. */
static void rp_build_run(struct rp_build* B, int t, int team){
    struct rp_grid* const g = B->g;
    const struct rp_body* const b = B->b;
    struct rp_axis ax = B->ax, ay = B->ay;
    size_t lo, hi;
    rp_split(B->N, t, team, &lo, &hi);
    /* Column coordinates, and their extent.  They must fit the sort's 32 bits:
     * periodic sides have at most 1e9 columns; a far body along an open side
     * widens that side's columns instead (wider columns change nothing but
     * speed), and the coordinates are taken again. */
    for (;;){
        struct rp_grid_elem* e = g->elem[0];
        int32_t x0 = INT32_MAX, x1 = INT32_MIN, y0 = INT32_MAX, y1 = INT32_MIN;
        double far = 0.;
        int bad = 0;
        for (size_t i = lo; i < hi; i++){
            const double cx = b[i].x*ax.inv_h, cy = b[i].y*ay.inv_h;
            if (!(fabs(cx) < 1e18 && fabs(cy) < 1e18)){ bad = 1; break; }
            if (!ax.periodic && fabs(cx) > far) far = fabs(cx);
            if (!ay.periodic && fabs(cy) > far) far = fabs(cy);
            if (far >= RP_KEY_MAX) continue;
            const int32_t kx = (int32_t)rp_axis_cell(&ax, b[i].x);
            const int32_t ky = (int32_t)rp_axis_cell(&ay, b[i].y);
            e[i] = (struct rp_grid_elem){kx, ky, (uint32_t)i, 0};
            g->zi[i] = b[i].z;
            if (kx < x0) x0 = kx;
            if (kx > x1) x1 = kx;
            if (ky < y0) y0 = ky;
            if (ky > y1) y1 = ky;
        }
        B->t_err[t] = bad;
        B->t_far[t] = far;
        B->kmin[t][0] = x0; B->kmax[t][0] = x1;
        B->kmin[t][1] = y0; B->kmax[t][1] = y1;
        #pragma omp barrier
        #pragma omp single
        {
            double f = 0.;
            for (int u = 0; u < team; u++){
                if (B->t_err[u]) B->err = RP_GRID_TOO_FAR;
                if (B->t_far[u] > f) f = B->t_far[u];
            }
            B->again = !B->err && f >= RP_KEY_MAX;
            if (B->again){   /* columns 2^k times wider: |coordinate| < RP_KEY_MAX/2 */
                while (f >= 0.5*RP_KEY_MAX){
                    f *= 0.5;
                    if (!B->ax.periodic) B->ax.inv_h *= 0.5;
                    if (!B->ay.periodic) B->ay.inv_h *= 0.5;
                }
            }
        }
        if (B->err) return;
        if (!B->again) break;
        ax = B->ax;
        ay = B->ay;
        #pragma omp barrier
    }
    #pragma omp single
    {
        int32_t x0 = INT32_MAX, x1 = INT32_MIN, y0 = INT32_MAX, y1 = INT32_MIN;
        for (int u = 0; u < team; u++){
            if (B->kmin[u][0] < x0) x0 = B->kmin[u][0];
            if (B->kmax[u][0] > x1) x1 = B->kmax[u][0];
            if (B->kmin[u][1] < y0) y0 = B->kmin[u][1];
            if (B->kmax[u][1] > y1) y1 = B->kmax[u][1];
        }
        B->xmin = x0;
        B->ymin = y0;
        B->passes_x = rp_passes((uint32_t)((int64_t)x1 - x0));
        B->passes_y = rp_passes((uint32_t)((int64_t)y1 - y0));
    }
    /* LSD radix sort by (x, y), stable: each thread counts its own range, the
     * offsets are summed bucket by bucket in thread order, and each thread
     * moves its range in order, which is where the serial sort puts it. */
    const struct rp_grid_elem* src = g->elem[0];
    struct rp_grid_elem* dst = g->elem[1];
    uint32_t* const hist = g->hist + (size_t)t*RP_RADIX;
    const int passes = B->passes_y + B->passes_x;
    for (int p = 0; p < passes; p++){
        memset(hist, 0, RP_RADIX*sizeof(*hist));
        for (size_t s = lo; s < hi; s++) hist[rp_digit(B, &src[s], p)]++;
        #pragma omp barrier
        #pragma omp single
        {
            uint32_t at = 0;
            for (uint32_t d = 0; d < RP_RADIX; d++){
                for (int u = 0; u < team; u++){
                    uint32_t* h = g->hist + (size_t)u*RP_RADIX + d;
                    const uint32_t n = *h;
                    *h = at;
                    at += n;
                }
            }
        }
        for (size_t s = lo; s < hi; s++) dst[hist[rp_digit(B, &src[s], p)]++] = src[s];
        #pragma omp barrier
        const struct rp_grid_elem* tmp = src;
        src = dst;
        dst = (struct rp_grid_elem*)tmp;
    }
    /* Number the columns and rows: a column starts where (x, y) changes, a row
     * where x does. */
    uint32_t* const cnt = g->hist + (size_t)team*RP_RADIX;   /* 2 per thread */
    {
        uint32_t nc = 0, nr = 0;
        for (size_t s = lo; s < hi; s++){
            const int new_x = s == 0 || src[s].kx != src[s - 1].kx;
            nc += new_x || src[s].ky != src[s - 1].ky;
            nr += new_x;
        }
        cnt[2*t] = nc;
        cnt[2*t + 1] = nr;
    }
    #pragma omp barrier
    uint32_t c = 0, rw = 0;
    for (int u = 0; u < t; u++){ c += cnt[2*u]; rw += cnt[2*u + 1]; }
    #pragma omp single
    {
        uint32_t nc = 0, nr = 0;
        for (int u = 0; u < team; u++){ nc += cnt[2*u]; nr += cnt[2*u + 1]; }
        B->n_cells = nc;
        B->n_rows = nr;
        g->cell_start[nc] = (uint32_t)B->N;
        g->row_start[nr] = nc;
    }
    for (size_t s = lo; s < hi; s++){
        const int new_x = s == 0 || src[s].kx != src[s - 1].kx;
        if (new_x || src[s].ky != src[s - 1].ky){
            g->cell_start[c] = (uint32_t)s;
            g->cell_key[2*(size_t)c] = src[s].kx;
            g->cell_key[2*(size_t)c + 1] = src[s].ky;
            if (new_x) g->row_start[rw++] = c;
            c++;
        }
        const uint32_t i = src[s].i;
        g->order[s] = i;
        g->zs[s] = g->zi[i];
    }
    #pragma omp barrier
    /* the sort by z within each column, then the sweep, over contiguous column ranges */
    size_t c0, c1;
    rp_split(B->n_cells, t, team, &c0, &c1);
    for (size_t k = c0; k < c1; k++){
        const uint32_t s0 = g->cell_start[k];
        rp_sort_by_z(g->zs + s0, g->order + s0, g->cell_start[k + 1] - s0);
    }
    #pragma omp barrier
    struct rp_pairbuf pb = t == 0 ? (struct rp_pairbuf){B->pairs, B->cap, 0}
                                  : (struct rp_pairbuf){&g->part[t], &g->part_cap[t], 0};
    B->t_err[t] = rp_grid_sweep(g, B->n_rows, B->box, b, &ax, &ay, (uint32_t)c0, (uint32_t)c1,
                                B->range, B->skin, &pb);
    B->part_n[t] = pb.n;
}

int rp_grid_pairs(struct rp_grid* g, const struct rp_box* box, const struct rp_body* b,
                  size_t N, double range, double skin,
                  struct rp_pair** pairs, size_t* cap, size_t* n_pairs, int threads){
    *n_pairs = 0;
    if (N < 2) return RP_GRID_OK;
    if (N >= UINT32_MAX) return RP_GRID_NOMEM;
    struct rp_build B;
    memset(&B, 0, sizeof(B));
    int err = rp_axis_make(&B.ax, box->periodic_xy, box->Lx, range, 3);
    if (!err) err = rp_axis_make(&B.ay, box->periodic_xy, box->Ly, range, box->sheared ? 4 : 3);
    if (!err && box->periodic_z && !(box->Lz >= 3.*range)) err = RP_GRID_BOX_TOO_SMALL;
    if (err) return err;
    int nt = rp_threads_for(threads, N);
    if (nt > RP_GRID_MAX_THREADS) nt = RP_GRID_MAX_THREADS;
    if ((err = rp_grid_reserve(g, N, nt))) return err;
    B.g = g; B.box = box; B.b = b; B.N = N; B.range = range; B.skin = skin;
    B.pairs = pairs; B.cap = cap;
    int used = 1;
    if (nt <= 1){
        rp_build_run(&B, 0, 1);
    }else{
#ifdef RP_OPENMP
        #pragma omp parallel num_threads(nt)
        {
            const int team = omp_get_num_threads();
            #pragma omp single
            used = team;
            rp_build_run(&B, omp_get_thread_num(), team);
        }
#endif
    }
    if (B.err) return B.err;
    /* join the threads' pairs after thread 0's, in thread order */
    size_t total = 0;
    for (int t = 0; t < used; t++){
        if (B.t_err[t]) return RP_GRID_NOMEM;
        total += B.part_n[t];
    }
    if (*cap < total){
        size_t c = *cap ? *cap : 1024;
        while (c < total) c *= 2;
        struct rp_pair* p = realloc(*pairs, c*sizeof(*p));
        if (p == NULL) return RP_GRID_NOMEM;
        *pairs = p;
        *cap = c;
    }
    size_t at = B.part_n[0];
    for (int t = 1; t < used; t++){
        if (B.part_n[t]) memcpy(*pairs + at, g->part[t], B.part_n[t]*sizeof(**pairs));
        at += B.part_n[t];
    }
    *n_pairs = total;
    return RP_GRID_OK;
}

long long rp_grid_pairs_sim(struct reb_simulation* r, double skin, int threads,
                            uint32_t* out, size_t cap, int repeats){
    const size_t N = r->N > 0 ? (size_t)r->N : 0;
    struct rp_box box;
    if (rp_box_of_simulation(r, &box) || !(skin >= 0.)) return -10;
    struct rp_body* b = malloc((N ? N : 1)*sizeof(*b));
    if (!b) return RP_GRID_NOMEM;
    double rmax = 0.;
    for (size_t i = 0; i < N; i++){
        const struct reb_particle* p = &r->particles[i];
        b[i] = (struct rp_body){p->x, p->y, p->z, p->r, p->vx, p->vy, p->vz, p->m};
        rp_box_wrap(&box, &b[i]);
        if (p->r > rmax) rmax = p->r;
    }
    struct rp_grid g;
    memset(&g, 0, sizeof(g));
    struct rp_pair* pairs = NULL;
    size_t pcap = 0, n = 0;
    int err = 0;
    for (int k = 0; k < (repeats > 1 ? repeats : 1) && !err; k++){
        err = rp_grid_pairs(&g, &box, b, N, 2.*rmax + skin, skin, &pairs, &pcap, &n, threads);
    }
    for (size_t k = 0; !err && k < n && k < cap; k++){
        out[2*k] = pairs[k].i;
        out[2*k + 1] = pairs[k].j;
    }
    free(pairs);
    free(b);
    rp_grid_free(&g);
    return err ? err : (long long)n;
}
