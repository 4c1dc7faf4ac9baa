/**
 * grid.c: the neighbour grid over the (sheared) periodic box.
 *
 * Cells are columns in x and y, at least one interaction range wide; only
 * occupied columns exist, kept in an open-addressing hash table keyed by their
 * integer coordinates, so a build costs O(N) whatever the box area (a T2 box
 * is 90% empty).  Within a column the bodies are sorted by z, and two columns
 * are compared through a sliding z window of one range, so a thick layer costs
 * no more than a thin one of the same volume density, while a ring's thin
 * layer needs only five column lookups per occupied column (a 3D cell grid
 * needs fourteen).  A build is a counting sort into columns, a sort by z
 * within each, and a half-stencil sweep over occupied columns: each unordered
 * pair of neighbouring columns is visited once, so each pair of bodies is
 * found once.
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

/* Most threads the grid's sweep uses (more are not asked for on 2-64 cores). */
#define RP_GRID_MAX_THREADS 64

#define RP_EMPTY UINT32_MAX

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
    free(g->cell_of);
    free(g->order);
    free(g->zs);
    free(g->cell_key);
    free(g->cell_start);
    free(g->table);
    memset(g, 0, sizeof(*g));
}

static size_t rp_table_size(size_t N){
    size_t T = 16;
    while (T < 4*N) T *= 2;     /* load <= 1/4: a miss costs ~1.2 probes */
    return T;
}

static int rp_grid_reserve(struct rp_grid* g, size_t N){
    if (g->cap_bodies < N){
        uint32_t* a = realloc(g->cell_of, N*sizeof(*a));
        if (a) g->cell_of = a;
        uint32_t* o = realloc(g->order, N*sizeof(*o));
        if (o) g->order = o;
        double* z = realloc(g->zs, N*sizeof(*z));
        if (z) g->zs = z;
        if (!a || !o || !z) return RP_GRID_NOMEM;
        g->cap_bodies = N;
    }
    if (g->cap_cells < N){
        int64_t* k = realloc(g->cell_key, 2*N*sizeof(*k));
        if (k) g->cell_key = k;
        uint32_t* s = realloc(g->cell_start, (N + 1)*sizeof(*s));
        if (s) g->cell_start = s;
        if (!k || !s) return RP_GRID_NOMEM;
        g->cap_cells = N;
    }
    const size_t T = rp_table_size(N);
    if (g->cap_table < T){
        uint32_t* t = realloc(g->table, T*sizeof(*t));
        if (!t) return RP_GRID_NOMEM;
        g->table = t;
        g->cap_table = T;
    }
    return RP_GRID_OK;
}

static inline size_t rp_cell_hash(int64_t ix, int64_t iy){
    uint64_t h = (uint64_t)ix*0x9E3779B97F4A7C15ull ^ (uint64_t)iy*0xC2B2AE3D27D4EB4Full;
    h ^= h >> 31;
    h *= 0xD6E8FEB86659FD93ull;
    h ^= h >> 32;
    return (size_t)h;
}

static inline uint32_t rp_grid_find(const struct rp_grid* g, size_t mask, int64_t ix, int64_t iy){
    size_t s = rp_cell_hash(ix, iy) & mask;
    for (;;){
        const uint32_t c = g->table[s];
        if (c == RP_EMPTY) return RP_EMPTY;
        const int64_t* k = g->cell_key + 2*(size_t)c;
        if (k[0] == ix && k[1] == iy) return c;
        s = (s + 1) & mask;
    }
}

/* Column id of (ix, iy), creating the column if it is new. */
static inline uint32_t rp_grid_insert(struct rp_grid* g, size_t mask, uint32_t* n_cells,
                                      int64_t ix, int64_t iy){
    size_t s = rp_cell_hash(ix, iy) & mask;
    for (;;){
        const uint32_t c = g->table[s];
        if (c == RP_EMPTY){
            const uint32_t n = (*n_cells)++;
            int64_t* k = g->cell_key + 2*(size_t)n;
            k[0] = ix; k[1] = iy;
            g->cell_start[n] = 0;   /* used as the count until the prefix sum */
            g->table[s] = n;
            return n;
        }
        const int64_t* k = g->cell_key + 2*(size_t)c;
        if (k[0] == ix && k[1] == iy) return c;
        s = (s + 1) & mask;
    }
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

/* Wrap a column coordinate at most one period off (no division). */
static inline int64_t rp_axis_wrap1(const struct rp_axis* a, int64_t i){
    if (!a->periodic) return i;
    if (i < 0) return i + a->n;
    if (i >= a->n) return i - a->n;
    return i;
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

/* The half-stencil sweep of columns [c0, c1): itself, (0, +1), (+1, -1..1);
 * pairs appended to pb.  Returns RP_GRID_OK or RP_GRID_NOMEM. */
static int rp_grid_sweep(const struct rp_grid* g, const struct rp_box* box, const struct rp_body* b,
                         const struct rp_axis* ax_, const struct rp_axis* ay_, size_t mask,
                         uint32_t c0, uint32_t c1, double range, double skin,
                         struct rp_pairbuf* pb_){
    const struct rp_axis ax = *ax_, ay = *ay_;
    struct rp_pairbuf pb = *pb_;
    const double f_slip = box->sheared ? box->slip*ay.inv_h : 0.;
    for (uint32_t c = c0; c < c1; c++){
        const int64_t ix = g->cell_key[2*(size_t)c], iy = g->cell_key[2*(size_t)c + 1];
        if (rp_self_pairs(g, box, b, c, range, skin, &pb)) return RP_GRID_NOMEM;
        uint32_t nb = rp_grid_find(g, mask, ix, rp_axis_wrap1(&ay, iy + 1));
        if (nb != RP_EMPTY && rp_column_pairs(g, box, b, c, nb, range, skin, &pb)) return RP_GRID_NOMEM;
        if (ax.periodic && ix == ax.n - 1){
            /* Across the x face: columns iy' of the first x column whose image,
             * spanning (iy' + f, iy' + 1 + f) in column units, meets (iy - 1, iy + 2). */
            const int64_t y_lo = rp_floor((double)iy - 2. - f_slip) + 1;
            const int64_t y_hi = -rp_floor(-((double)iy + 2. - f_slip)) - 1;
            for (int64_t jy = y_lo; jy <= y_hi; jy++){
                nb = rp_grid_find(g, mask, 0, rp_axis_wrap(&ay, jy));
                if (nb != RP_EMPTY && rp_column_pairs(g, box, b, c, nb, range, skin, &pb)){
                    return RP_GRID_NOMEM;
                }
            }
        }else{
            for (int64_t dy = -1; dy <= 1; dy++){
                nb = rp_grid_find(g, mask, ix + 1, rp_axis_wrap1(&ay, iy + dy));
                if (nb != RP_EMPTY && rp_column_pairs(g, box, b, c, nb, range, skin, &pb)){
                    return RP_GRID_NOMEM;
                }
            }
        }
    }
    pb_->n = pb.n;
    return RP_GRID_OK;
}

int rp_grid_pairs(struct rp_grid* g, const struct rp_box* box, const struct rp_body* b,
                  size_t N, double range, double skin,
                  struct rp_pair** pairs, size_t* cap, size_t* n_pairs, int threads){
    *n_pairs = 0;
    if (N < 2) return RP_GRID_OK;
    if (N >= RP_EMPTY) return RP_GRID_NOMEM;
    struct rp_axis ax, ay;
    int err = rp_axis_make(&ax, box->periodic_xy, box->Lx, range, 3);
    if (!err) err = rp_axis_make(&ay, box->periodic_xy, box->Ly, range, box->sheared ? 4 : 3);
    if (!err && box->periodic_z && !(box->Lz >= 3.*range)) err = RP_GRID_BOX_TOO_SMALL;
    if (err) return err;
    if ((err = rp_grid_reserve(g, N))) return err;

    /* Counting sort of the bodies into occupied columns, then by z. */
    const size_t T = rp_table_size(N);
    const size_t mask = T - 1;
    memset(g->table, 0xff, T*sizeof(*g->table));
    uint32_t n_cells = 0;
    for (size_t i = 0; i < N; i++){
        const double cx = b[i].x*ax.inv_h, cy = b[i].y*ay.inv_h;
        if (!(fabs(cx) < 1e18 && fabs(cy) < 1e18)) return RP_GRID_TOO_FAR;
        const uint32_t c = rp_grid_insert(g, mask, &n_cells, rp_axis_cell(&ax, b[i].x),
                                          rp_axis_cell(&ay, b[i].y));
        g->cell_of[i] = c;
        g->cell_start[c]++;
    }
    uint32_t sum = 0;
    for (uint32_t c = 0; c < n_cells; c++){
        const uint32_t n = g->cell_start[c];
        g->cell_start[c] = sum;
        sum += n;
    }
    g->cell_start[n_cells] = sum;
    for (size_t i = 0; i < N; i++){
        const uint32_t s = g->cell_start[g->cell_of[i]]++;
        g->order[s] = (uint32_t)i;
        g->zs[s] = b[i].z;
    }
    for (uint32_t c = n_cells; c > 0; c--) g->cell_start[c] = g->cell_start[c - 1];
    g->cell_start[0] = 0;
    /* The sort by z within each column and the half-stencil sweep: threaded over
     * contiguous ranges of columns (static schedule), each thread into its own
     * pair buffer, the buffers then joined in thread order -- the pairs in the
     * order of the serial sweep, whatever the threads. */
    const int nt = rp_threads_for(threads, n_cells);
    if (nt <= 1){
        for (uint32_t c = 0; c < n_cells; c++){
            const uint32_t s0 = g->cell_start[c];
            rp_sort_by_z(g->zs + s0, g->order + s0, g->cell_start[c + 1] - s0);
        }
        struct rp_pairbuf pb = {pairs, cap, 0};
        if (rp_grid_sweep(g, box, b, &ax, &ay, mask, 0, n_cells, range, skin, &pb)) return RP_GRID_NOMEM;
        *n_pairs = pb.n;
        return RP_GRID_OK;
    }
#ifdef RP_OPENMP
    struct rp_pair* part[RP_GRID_MAX_THREADS] = {0};
    size_t part_cap[RP_GRID_MAX_THREADS] = {0}, part_n[RP_GRID_MAX_THREADS] = {0};
    const int nth = nt < RP_GRID_MAX_THREADS ? nt : RP_GRID_MAX_THREADS;
    int failed = 0, used = 1;
    #pragma omp parallel num_threads(nth)
    {
        #pragma omp for schedule(static)
        for (uint32_t c = 0; c < n_cells; c++){
            const uint32_t s0 = g->cell_start[c];
            rp_sort_by_z(g->zs + s0, g->order + s0, g->cell_start[c + 1] - s0);
        }
        const int t = omp_get_thread_num(), team = omp_get_num_threads();
        #pragma omp single
        used = team;
        /* the static schedule of the loop above, by hand: range t of team */
        const uint32_t q = n_cells/(uint32_t)team, rem = n_cells%(uint32_t)team;
        const uint32_t c0 = (uint32_t)t*q + ((uint32_t)t < rem ? (uint32_t)t : rem);
        const uint32_t c1 = c0 + q + ((uint32_t)t < rem ? 1u : 0u);
        struct rp_pairbuf pb = {&part[t], &part_cap[t], 0};
        if (rp_grid_sweep(g, box, b, &ax, &ay, mask, c0, c1, range, skin, &pb)){
            #pragma omp atomic write
            failed = 1;
        }
        part_n[t] = pb.n;
    }
    size_t total = 0;
    for (int t = 0; t < used; t++) total += part_n[t];
    if (!failed && *cap < total){
        size_t c = *cap ? *cap : 1024;
        while (c < total) c *= 2;
        struct rp_pair* p = realloc(*pairs, c*sizeof(*p));
        if (p == NULL) failed = 1;
        else{
            *pairs = p;
            *cap = c;
        }
    }
    size_t at = 0;
    for (int t = 0; t < used; t++){
        if (!failed && part_n[t]) memcpy(*pairs + at, part[t], part_n[t]*sizeof(**pairs));
        at += part_n[t];
        free(part[t]);
    }
    if (failed) return RP_GRID_NOMEM;
    *n_pairs = total;
    return RP_GRID_OK;
#else
    return RP_GRID_NOMEM;   /* unreachable: without OpenMP nt is 1 */
#endif
}
