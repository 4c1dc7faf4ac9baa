/**
 * order.c: re-sort a simulation's particles along the contact grid (cache order).
 *
 * REBOUND keeps its particles in the order they were added; after a few
 * orbits of shear and collisions a particle's contact partners lie anywhere
 * in memory, and at N >= 1e4 every pair costs a cache miss.  rp_sim_sort puts
 * the particles in the order of x columns one contact range wide (x major)
 * and, within a column, of y: a particle's partners are then within its own
 * column or the two next ones, a few column lengths away in memory.  The
 * order keeps for many orbits, because the shear moves particles along y
 * (which only rotates a column's order) and they wander little in x.
 *
 * ringplug's per-particle state moves with the particles: the contact memory
 * (pairs in contact, remapped as a checkpoint would be, contact.c), the
 * cached self-gravity (gravity.c); REBOUND's gravity tree, which holds particle
 * indices, is dropped and rebuilt at its next use.  The permutation is
 * returned so that the caller (ringplug.Patch) keeps each particle's identity.
 * Call it between steps only.  The order is fixed by the positions (ties by
 * the old index), so a resumed run sorts to the same order.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "ringplug.h"
#include "grid.h"
#include "threads.h"

int rp_contacts_permute_force(struct reb_simulation* r, struct rebx_force* f,
                              const uint32_t* new_of_old, size_t N, double* range);   /* contact.c */
int rp_gravity_permute_force(struct reb_simulation* r, struct rebx_force* f,
                             const uint32_t* old_of_new, size_t N);                   /* gravity.c */
void reb_tree_delete(struct reb_simulation* const r);   /* REBOUND's tree.c, not in rebound.h */

struct rp_sort_key {
    int64_t column;
    double y;
    uint32_t old;
};

static int rp_sort_key_cmp(const void* a, const void* b){
    const struct rp_sort_key* p = a;
    const struct rp_sort_key* q = b;
    if (p->column != q->column) return p->column < q->column ? -1 : 1;
    if (p->y != q->y) return p->y < q->y ? -1 : 1;
    return p->old < q->old ? -1 : (p->old > q->old);
}

/* One column's keys in rp_sort_key_cmp's order: insertion sort, since between
 * two re-sorts a column's order changes little (the shear moves its bodies
 * along y nearly together), then qsort if that takes more than 8 moves per key
 * (a first sort). */
static void rp_sort_column(struct rp_sort_key* k, size_t n){
    size_t moves = 0;
    for (size_t a = 1; a < n; a++){
        if (rp_sort_key_cmp(&k[a - 1], &k[a]) <= 0) continue;
        const struct rp_sort_key v = k[a];
        size_t b = a;
        while (b > 0 && rp_sort_key_cmp(&k[b - 1], &v) > 0){
            k[b] = k[b - 1];
            b--;
        }
        k[b] = v;
        moves += a - b;
        if (moves > 8*n){
            qsort(k, n, sizeof(*k), rp_sort_key_cmp);
            return;
        }
    }
}

/* key[0..N) in rp_sort_key_cmp's order, which is total (ties by the old index):
 * the same result as one qsort, by a counting sort into the columns (stable)
 * and a qsort of each column, the columns on the threads (at 1e5 bodies one
 * qsort took ~15 ms, serial).  One qsort when the columns span more than 2N
 * (an open box with far bodies). */
static int rp_sort_keys(struct rp_sort_key* key, size_t N, int nt){
    int64_t c0 = key[0].column, c1 = key[0].column;
    for (size_t i = 1; i < N; i++){
        if (key[i].column < c0) c0 = key[i].column;
        if (key[i].column > c1) c1 = key[i].column;
    }
    const uint64_t span = (uint64_t)c1 - (uint64_t)c0 + 1u;
    if (span > 2*(uint64_t)N + 1024u){
        qsort(key, N, sizeof(*key), rp_sort_key_cmp);
        return 0;
    }
    const size_t nc = (size_t)span;
    uint32_t* start = calloc(nc + 1, sizeof(*start));
    struct rp_sort_key* out = malloc(N*sizeof(*out));
    if (!start || !out){
        free(start); free(out);
        return -1;
    }
    for (size_t i = 0; i < N; i++) start[(size_t)(key[i].column - c0) + 1]++;
    for (size_t c = 0; c < nc; c++) start[c + 1] += start[c];
    for (size_t i = 0; i < N; i++){
        const size_t c = (size_t)(key[i].column - c0);
        out[start[c]++] = key[i];
    }
    /* start[c] is now the end of column c, the start of c + 1 */
    #pragma omp parallel for schedule(dynamic, 16) num_threads(nt) if(nt > 1)
    for (size_t c = 0; c < nc; c++){
        const size_t a = c ? start[c - 1] : 0;
        rp_sort_column(out + a, start[c] - a);
    }
    memcpy(key, out, N*sizeof(*key));
    free(start);
    free(out);
    return 0;
}

/* Sort r's particles (see the head comment); old_of_new[k] (N entries, may be
 * NULL) receives the old index of the particle now at k.  Returns 0, or -1
 * (no memory, a bad box or particle: nothing changed). */
int rp_sim_sort(struct reb_simulation* r, int64_t* old_of_new){
    const size_t N = r->N > 0 ? (size_t)r->N : 0;
    if (N < 2 || N >= UINT32_MAX) return N < 2 ? 0 : -1;
    struct rp_box box;
    if (rp_box_of_simulation(r, &box)) return -1;
    /* The contact range sets the column width (a contact force, if any, says). */
    double range = 0.;
    const struct rebx_extras* rebx = r->extras;
    struct reb_particle* ps = r->particles;
    if (rebx){
        for (const struct rebx_node* nd = rebx->additional_forces; nd && range == 0.; nd = nd->next){
            if (nd->object) rp_contacts_permute_force(r, nd->object, NULL, N, &range);
        }
    }
    if (!(range > 0.)){
        for (size_t i = 0; i < N; i++) range = 2.*ps[i].r > range ? 2.*ps[i].r : range;
    }
    if (!(range > 0. && isfinite(range))) return -1;
    struct rp_sort_key* key = malloc(N*sizeof(*key));
    uint32_t* old = malloc(N*sizeof(*old));
    uint32_t* new_of_old = malloc(N*sizeof(*new_of_old));
    struct reb_particle* tmp = malloc(N*sizeof(*tmp));
    if (!key || !old || !new_of_old || !tmp){
        free(key); free(old); free(new_of_old); free(tmp);
        return -1;
    }
    const double inv = 1./range;
    const int nt = rp_threads_for(rp_sim_threads(r), N);
    int ok = 1;
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1) reduction(&:ok)
    for (size_t i = 0; i < N; i++){
        struct rp_body b = {ps[i].x, ps[i].y, ps[i].z, ps[i].r, ps[i].vx, ps[i].vy, ps[i].vz, ps[i].m};
        const int in = fabs(b.x) < RP_POS_MAX && fabs(b.y) < RP_POS_MAX;
        ok &= in;
        if (in) rp_box_wrap(&box, &b);
        key[i] = (struct rp_sort_key){in ? rp_floor(b.x*inv) : 0, b.y, (uint32_t)i};
    }
    if (!ok){
        free(key); free(old); free(new_of_old); free(tmp);
        return -1;
    }
    if (rp_sort_keys(key, N, nt)){
        free(key); free(old); free(new_of_old); free(tmp);
        return -1;
    }
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
    for (size_t k = 0; k < N; k++){
        old[k] = key[k].old;
        new_of_old[key[k].old] = (uint32_t)k;
        tmp[k] = ps[key[k].old];
    }
    #pragma omp parallel for schedule(static) num_threads(nt) if(nt > 1)
    for (size_t k = 0; k < N; k++) ps[k] = tmp[k];
    if (rebx){
        for (const struct rebx_node* nd = rebx->additional_forces; nd; nd = nd->next){
            if (nd->object == NULL) continue;
            rp_contacts_permute_force(r, nd->object, new_of_old, N, NULL);
            rp_gravity_permute_force(r, nd->object, old, N);
        }
    }
    if (r->tree_root) reb_tree_delete(r);
    if (old_of_new) for (size_t k = 0; k < N; k++) old_of_new[k] = old[k];
    free(key); free(old); free(new_of_old); free(tmp);
    return 0;
}
