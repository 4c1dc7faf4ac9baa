/**
 * grid.c: the neighbour grid over the (sheared) periodic box.
 *
 * Cells are cubes of at least the interaction range; only occupied cells
 * exist, kept in an open-addressing hash table keyed by their integer
 * coordinates, so a build costs O(N) whatever the box volume (a T2 box is 90%
 * empty).  A build is a counting sort of the bodies into cells followed by a
 * half-stencil sweep over occupied cells (each unordered pair of neighbouring
 * cells is visited once, so each pair of bodies is found once).
 *
 * Periodic sides are divided into a whole number of cells, so the y and z
 * neighbours of a border cell are simply the cells at the other border.  The
 * +x neighbours of the last x column are the first column's image, which is
 * displaced in y by the slip s: a cell there touches the images of four cells
 * of the first column (three when s is a whole number of cells), found from
 * s at this time.  Hence at least three cells per periodic side, four along a
 * sheared y: fewer would let the stencil reach a cell twice.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "grid.h"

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

double rp_grid_min_side(double range, int along_y_sheared){
    return (along_y_sheared ? 4. : 3.)*range;
}

void rp_grid_free(struct rp_grid* g){
    free(g->cell_of);
    free(g->order);
    free(g->cell_key);
    free(g->cell_start);
    free(g->table);
    memset(g, 0, sizeof(*g));
}

static int rp_grid_reserve(struct rp_grid* g, size_t N){
    if (g->cap_bodies < N){
        uint32_t* a = realloc(g->cell_of, N*sizeof(*a));
        if (a) g->cell_of = a;
        uint32_t* o = realloc(g->order, N*sizeof(*o));
        if (o) g->order = o;
        if (!a || !o) return RP_GRID_NOMEM;
        g->cap_bodies = N;
    }
    if (g->cap_cells < N){
        int64_t* k = realloc(g->cell_key, 3*N*sizeof(*k));
        if (k) g->cell_key = k;
        uint32_t* s = realloc(g->cell_start, (N + 1)*sizeof(*s));
        if (s) g->cell_start = s;
        if (!k || !s) return RP_GRID_NOMEM;
        g->cap_cells = N;
    }
    size_t T = 16;
    while (T < 2*N) T *= 2;
    if (g->cap_table < T){
        uint32_t* t = realloc(g->table, T*sizeof(*t));
        if (!t) return RP_GRID_NOMEM;
        g->table = t;
        g->cap_table = T;
    }
    return RP_GRID_OK;
}

static inline size_t rp_cell_hash(int64_t ix, int64_t iy, int64_t iz){
    uint64_t h = (uint64_t)ix*0x9E3779B97F4A7C15ull
               ^ (uint64_t)iy*0xC2B2AE3D27D4EB4Full
               ^ (uint64_t)iz*0x165667B19E3779F9ull;
    h ^= h >> 31;
    h *= 0xD6E8FEB86659FD93ull;
    h ^= h >> 32;
    return (size_t)h;
}

static inline uint32_t rp_grid_find(const struct rp_grid* g, size_t mask,
                                    int64_t ix, int64_t iy, int64_t iz){
    size_t s = rp_cell_hash(ix, iy, iz) & mask;
    for (;;){
        const uint32_t c = g->table[s];
        if (c == RP_EMPTY) return RP_EMPTY;
        const int64_t* k = g->cell_key + 3*(size_t)c;
        if (k[0] == ix && k[1] == iy && k[2] == iz) return c;
        s = (s + 1) & mask;
    }
}

/* Cell id of (ix, iy, iz), creating the cell if it is new. */
static inline uint32_t rp_grid_insert(struct rp_grid* g, size_t mask, uint32_t* n_cells,
                                      int64_t ix, int64_t iy, int64_t iz){
    size_t s = rp_cell_hash(ix, iy, iz) & mask;
    for (;;){
        const uint32_t c = g->table[s];
        if (c == RP_EMPTY){
            const uint32_t n = (*n_cells)++;
            int64_t* k = g->cell_key + 3*(size_t)n;
            k[0] = ix; k[1] = iy; k[2] = iz;
            g->cell_start[n] = 0;   /* used as the count until the prefix sum */
            g->table[s] = n;
            return n;
        }
        const int64_t* k = g->cell_key + 3*(size_t)c;
        if (k[0] == ix && k[1] == iy && k[2] == iz) return c;
        s = (s + 1) & mask;
    }
}

/* One axis of the grid. */
struct rp_axis {
    int periodic;
    int64_t n;       /* cells along a periodic side */
    double h;        /* cell size (m) */
    double inv_h;
    double half_L;
};

static int rp_axis_make(struct rp_axis* a, int periodic, double L, double range, int min_cells){
    a->periodic = periodic;
    if (periodic){
        const double n = floor(L/range);
        if (!(n >= (double)min_cells)) return RP_GRID_BOX_TOO_SMALL;
        a->n = n > 1e9 ? (int64_t)1e9 : (int64_t)n;   /* more cells than bodies help nothing */
        a->h = L/(double)a->n;
        a->half_L = 0.5*L;
    }else{
        a->n = 0;
        a->h = range;
        a->half_L = 0.;
    }
    a->inv_h = 1./a->h;
    return RP_GRID_OK;
}

/* Cell coordinate of a wrapped position. */
static inline int64_t rp_axis_cell(const struct rp_axis* a, double x){
    if (a->periodic){
        int64_t i = (int64_t)((x + a->half_L)*a->inv_h);   /* >= 0 up to round-off */
        if (i < 0) i = 0;
        if (i >= a->n) i = a->n - 1;
        return i;
    }
    return rp_floor(x*a->inv_h);
}

static inline int64_t rp_axis_wrap(const struct rp_axis* a, int64_t i){
    if (!a->periodic) return i;
    if (i < 0) return i + a->n*((-i + a->n - 1)/a->n);
    return i % a->n;
}

struct rp_pairbuf {
    struct rp_pair** pairs;
    size_t* cap;
    size_t n;
};

static inline int rp_pairbuf_push(struct rp_pairbuf* pb, uint32_t i, uint32_t j){
    if (pb->n == *pb->cap){
        size_t c = *pb->cap ? 2*(*pb->cap) : 1024;
        struct rp_pair* p = realloc(*pb->pairs, c*sizeof(*p));
        if (!p) return RP_GRID_NOMEM;
        *pb->pairs = p;
        *pb->cap = c;
    }
    (*pb->pairs)[pb->n++] = (i < j) ? (struct rp_pair){i, j} : (struct rp_pair){j, i};
    return RP_GRID_OK;
}

static inline int rp_close(const struct rp_box* box, const struct rp_body* bi,
                           const struct rp_body* bj, double skin){
    double dx, dy, dz, dvy;
    rp_box_separation(box, bi, bj, &dx, &dy, &dz, &dvy);
    const double reach = bi->r + bj->r + skin;
    return dx*dx + dy*dy + dz*dz < reach*reach;
}

/* Pairs between two different cells. */
static int rp_cell_pairs(const struct rp_grid* g, const struct rp_box* box, const struct rp_body* b,
                         uint32_t ca, uint32_t cb, double skin, struct rp_pairbuf* pb){
    for (uint32_t sa = g->cell_start[ca]; sa < g->cell_start[ca + 1]; sa++){
        const uint32_t i = g->order[sa];
        for (uint32_t sb = g->cell_start[cb]; sb < g->cell_start[cb + 1]; sb++){
            const uint32_t j = g->order[sb];
            if (rp_close(box, &b[i], &b[j], skin)){
                if (rp_pairbuf_push(pb, i, j)) return RP_GRID_NOMEM;
            }
        }
    }
    return RP_GRID_OK;
}

int rp_grid_pairs(struct rp_grid* g, const struct rp_box* box, const struct rp_body* b,
                  size_t N, double range, double skin,
                  struct rp_pair** pairs, size_t* cap, size_t* n_pairs){
    *n_pairs = 0;
    if (N < 2) return RP_GRID_OK;
    if (N >= RP_EMPTY) return RP_GRID_NOMEM;
    struct rp_axis ax, ay, az;
    int err = rp_axis_make(&ax, box->periodic_xy, box->Lx, range, 3);
    if (!err) err = rp_axis_make(&ay, box->periodic_xy, box->Ly, range, box->sheared ? 4 : 3);
    if (!err) err = rp_axis_make(&az, box->periodic_z, box->Lz, range, 3);
    if (err) return err;
    if ((err = rp_grid_reserve(g, N))) return err;

    /* Counting sort of the bodies into occupied cells. */
    size_t T = 16;
    while (T < 2*N) T *= 2;
    const size_t mask = T - 1;
    memset(g->table, 0xff, T*sizeof(*g->table));
    uint32_t n_cells = 0;
    for (size_t i = 0; i < N; i++){
        const double cx = b[i].x*ax.inv_h, cy = b[i].y*ay.inv_h, cz = b[i].z*az.inv_h;
        if (!(fabs(cx) < 1e18 && fabs(cy) < 1e18 && fabs(cz) < 1e18)) return RP_GRID_TOO_FAR;
        const uint32_t c = rp_grid_insert(g, mask, &n_cells, rp_axis_cell(&ax, b[i].x),
                                          rp_axis_cell(&ay, b[i].y), rp_axis_cell(&az, b[i].z));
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
        g->order[g->cell_start[g->cell_of[i]]++] = (uint32_t)i;
    }
    for (uint32_t c = n_cells; c > 0; c--) g->cell_start[c] = g->cell_start[c - 1];
    g->cell_start[0] = 0;

    /* Half-stencil sweep over occupied cells. */
    struct rp_pairbuf pb = {pairs, cap, 0};
    const double f_slip = box->sheared ? box->slip*ay.inv_h : 0.;
    for (uint32_t c = 0; c < n_cells; c++){
        const int64_t* k = g->cell_key + 3*(size_t)c;
        const int64_t ix = k[0], iy = k[1], iz = k[2];
        /* Within the cell. */
        for (uint32_t sa = g->cell_start[c]; sa < g->cell_start[c + 1]; sa++){
            const uint32_t i = g->order[sa];
            for (uint32_t sb = sa + 1; sb < g->cell_start[c + 1]; sb++){
                const uint32_t j = g->order[sb];
                if (rp_close(box, &b[i], &b[j], skin)){
                    if (rp_pairbuf_push(&pb, i, j)) return RP_GRID_NOMEM;
                }
            }
        }
        /* (0, 0, +1) and (0, +1, -1..1). */
        uint32_t nb = rp_grid_find(g, mask, ix, iy, rp_axis_wrap(&az, iz + 1));
        if (nb != RP_EMPTY && rp_cell_pairs(g, box, b, c, nb, skin, &pb)) return RP_GRID_NOMEM;
        const int64_t iy1 = rp_axis_wrap(&ay, iy + 1);
        for (int dz = -1; dz <= 1; dz++){
            nb = rp_grid_find(g, mask, ix, iy1, rp_axis_wrap(&az, iz + dz));
            if (nb != RP_EMPTY && rp_cell_pairs(g, box, b, c, nb, skin, &pb)) return RP_GRID_NOMEM;
        }
        /* (+1, dy, dz): across the x face, the first column's image is
         * displaced by the slip, so the y cells it touches are shifted. */
        int64_t jx = ix + 1, y_lo = iy - 1, y_hi = iy + 1;
        if (ax.periodic && ix == ax.n - 1){
            jx = 0;
            /* cells iy' whose image spans (iy' + f, iy' + 1 + f) cells meets (iy - 1, iy + 2) */
            y_lo = rp_floor((double)iy - 2. - f_slip) + 1;
            y_hi = -rp_floor(-((double)iy + 2. - f_slip)) - 1;
        }
        for (int64_t jy = y_lo; jy <= y_hi; jy++){
            const int64_t wy = rp_axis_wrap(&ay, jy);
            for (int dz = -1; dz <= 1; dz++){
                nb = rp_grid_find(g, mask, jx, wy, rp_axis_wrap(&az, iz + dz));
                if (nb != RP_EMPTY && rp_cell_pairs(g, box, b, c, nb, skin, &pb)) return RP_GRID_NOMEM;
            }
        }
    }
    *n_pairs = pb.n;
    return RP_GRID_OK;
}
