/**
 * gravity.c: self-gravity refreshed every few steps (REBOUNDx force
 * "ringplug_gravity").
 *
 * The reference study evaluates self-gravity only every 50 steps and reuses
 * the accelerations in between: the ring's gravitational field changes on the
 * orbital time scale, contacts on a much shorter one.  This force computes the
 * self-gravity with one of REBOUND's own modules (tree with shear ghost boxes,
 * or direct summation) at the first force evaluation of every `every`-th step
 * (steps_done % every == 0, so a run resumed from a checkpoint taken at such a
 * step refreshes exactly when an uninterrupted run would), caches it per
 * particle, and adds the cached value at every other evaluation.  The
 * simulation's own gravity must be "none" so REBOUND does not compute it again.
 *
 * Parameters (struct rp_gravity):
 *   module (int, REB_GRAVITY_TREE or REB_GRAVITY_BASIC, required)
 *   every  (uint64, steps between refreshes, >= 1, required)
 * Counters: refreshes (number of gravity evaluations so far).
 */
#include <stdlib.h>
#include <string.h>
#include "ringplug.h"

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
};

static void rp_gravity_free(void* p){
    struct rp_gravity* g = p;
    free(g->acc);
    free(g->saved);
    free(g);
}

static int rp_gravity_refresh(struct reb_simulation* r, struct rp_gravity* g,
                              struct reb_particle* ps, size_t N){
    if (g->N_allocated < N){
        double* a = realloc(g->acc, 3*N*sizeof(double));
        if (a) g->acc = a;
        double* s = realloc(g->saved, 3*N*sizeof(double));
        if (s) g->saved = s;
        if (!a || !s) return -1;
        g->N_allocated = N;
    }
    for (size_t i = 0; i < N; i++){
        g->saved[3*i] = ps[i].ax; g->saved[3*i+1] = ps[i].ay; g->saved[3*i+2] = ps[i].az;
    }
    /* Let REBOUND's gravity module alone overwrite the accelerations. */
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
    const int due = (r->steps_done % g->every == 0) && g->refreshed_at != r->steps_done;
    if (due || g->N_cache != N || g->refreshed_at == RP_NEVER){
        if (rp_gravity_refresh(r, g, ps, N) != 0){
            reb_simulation_error(r, "ringplug: out of memory in the gravity cache.");
            r->status = REB_STATUS_GENERIC_ERROR;
            return;
        }
    }
    const double* a = g->acc;
    for (size_t i = 0; i < N; i++){
        ps[i].ax += a[3*i];
        ps[i].ay += a[3*i+1];
        ps[i].az += a[3*i+2];
    }
}

/* Turn a REBOUNDx force into the refreshed self-gravity; NULL on failure. */
struct rp_gravity* rp_gravity_setup(struct rebx_extras* rebx, struct rebx_force* force,
                                    int module, uint64_t every){
    if (every < 1 || (module != REB_GRAVITY_TREE && module != REB_GRAVITY_BASIC)) return NULL;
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

int64_t rp_gravity_refreshes(const struct rp_gravity* g){
    return g->refreshes;
}
