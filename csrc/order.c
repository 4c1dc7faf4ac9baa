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
    int ok = 1;
    for (size_t i = 0; i < N; i++){
        struct rp_body b = {ps[i].x, ps[i].y, ps[i].z, ps[i].r, ps[i].vx, ps[i].vy, ps[i].vz, ps[i].m};
        ok &= fabs(b.x) < RP_POS_MAX && fabs(b.y) < RP_POS_MAX;
        if (!ok) break;
        rp_box_wrap(&box, &b);
        key[i] = (struct rp_sort_key){rp_floor(b.x*inv), b.y, (uint32_t)i};
    }
    if (!ok){
        free(key); free(old); free(new_of_old); free(tmp);
        return -1;
    }
    qsort(key, N, sizeof(*key), rp_sort_key_cmp);
    for (size_t k = 0; k < N; k++){
        old[k] = key[k].old;
        new_of_old[key[k].old] = (uint32_t)k;
        tmp[k] = ps[key[k].old];
    }
    memcpy(ps, tmp, N*sizeof(*ps));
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
