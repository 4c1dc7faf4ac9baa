/**
 * compose.c: how ringplug's integrators and Hill terms live with REBOUNDx.
 *
 * Operators under ghill and ghill_rk4.  REBOUNDx 5.1's rebx_add_operator
 * places an updater operator (one that changes positions, velocities or
 * masses) in the step according to the integrator's name when the operator
 * is added: once after the step for ias15 and bs, half before and half after
 * for whfast, saba, leapfrog and eos; for any other name, ringplug's included,
 * it adds nothing and the operator never runs.  Recorders (operators that only
 * read) always get one step after.  REBOUND calls REBOUNDx's pre- and
 * post-timestep lists around every integrator's step, custom ones included,
 * so only the steps are missing.  At the start of each of their steps ghill
 * and ghill_rk4 therefore give every updater operator that is in neither list
 * half a step before and half a step after, the splitting REBOUNDx uses for
 * leapfrog (O(dt/2), integrator(dt), O(dt/2): symmetric, second order in the
 * coupling), and apply the first half at once, since REBOUND ran the
 * pre-timestep list just before calling the integrator.  An operator placed
 * explicitly with rebx_add_operator_step (Python: rebx.add_operator(op,
 * dtfraction, timing)) is left where it was put.  An updater loaded but never
 * added cannot be told apart from one added under these integrators, so it
 * runs too.  The scan costs a walk over a handful of list nodes per step.
 *
 * Guard.  ringplug.attach adds two REBOUNDx recorder operators, one before and
 * one after every step, sharing a struct rp_guard.  Before a step the guard
 * checks that the Hill terms still act: for ghill/ghill_rk4 that the
 * integrator is still the one attach chose and its state the one attach set
 * (a token: selecting the integrator again makes REBOUND create a fresh state
 * without frequencies); for the Hill force that the integrator is one that
 * integrates a velocity-dependent force correctly (ias15, bs) and the force is
 * still among REBOUNDx's forces; and, whatever the integrator, that REBOUND's
 * additional_forces is still REBOUNDx's walk while REBOUNDx has forces (a
 * function set there replaces them all).  (REBOUND's pre-/post-timestep
 * pointers, which carry the guard itself, are checked by ghill/ghill_rk4 before
 * their step and by the Hill force: rp_walks_replaced.)  Otherwise it reports a REBOUND error (which
 * stops the integration), keeps a copy of the particles and the time, and
 * after the step puts them back: no step is ever taken without the Hill terms.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "ringplug.h"

/* ------------------------------------------------------------ operators --- */

const struct rebx_node* rp_step_node(const struct rebx_node* n, const struct rebx_operator* op){
    for (; n != NULL; n = n->next){
        const struct rebx_step* s = n->object;
        if (s != NULL && s->operator == op) return n;
    }
    return NULL;
}

/* 1 if op is an updater that REBOUNDx left without a step (adopted below). */
static int rp_operator_unplaced(const struct rebx_extras* rebx, const struct rebx_operator* op){
    return op != NULL && op->operator_type == REBX_OPERATOR_UPDATER && op->step_function != NULL
        && rp_step_node(rebx->pre_timestep_modifications, op) == NULL
        && rp_step_node(rebx->post_timestep_modifications, op) == NULL;
}

int rp_operators_pending(const struct reb_simulation* r){
    const struct rebx_extras* rebx = r->extras;
    if (rebx == NULL) return 0;
    for (const struct rebx_node* n = rebx->allocated_operators; n != NULL; n = n->next){
        if (rp_operator_unplaced(rebx, n->object)) return 1;
    }
    return 0;
}

int rp_operators_adopt(struct reb_simulation* r){
    struct rebx_extras* rebx = r->extras;
    if (rebx == NULL) return 0;
    for (struct rebx_node* n = rebx->allocated_operators; n != NULL; n = n->next){
        struct rebx_operator* op = n->object;
        if (!rp_operator_unplaced(rebx, op)) continue;
        /* Both steps are prepended to their lists, not reached by a walk in
         * progress; REBOUND's pre-timestep walk is over by now anyway. */
        if (!rebx_add_operator_step(rebx, op, 0.5, REBX_TIMING_PRE)
            || !rebx_add_operator_step(rebx, op, 0.5, REBX_TIMING_POST)){
            rp_fail(r, "ringplug: could not give a REBOUNDx operator its steps "
                       "under the ghill integrator (out of memory?).");
            return -1;
        }
        op->step_function(r, op, 0.5*r->dt);
    }
    return 0;
}

/* ---------------------------------------------------------------- guard --- */

#define RP_NAME_MAX 64

struct rp_guard {
    struct rp_force_head head;
    int references;                      /* operators holding the state */
    char integrator[RP_NAME_MAX];        /* REBOUND's name of the integrator attach chose */
    uint64_t token;                      /* ghill/ghill_rk4: the token attach set */
    const struct rebx_force* hill_force; /* the Hill force, NULL for ghill/ghill_rk4 */
    int tripped;                         /* this step was refused: undo it afterwards */
    size_t N_saved;
    struct reb_particle* saved;
    double t_saved;
    uint64_t steps_saved;
};

/* Integrators that integrate a velocity-dependent force correctly: the Hill
 * force is taken at the velocity of each of their stages. */
static const char* const rp_fit_for_force[] = {"ias15", "bs", NULL};

static int rp_force_is_listed(const struct rebx_extras* rebx, const struct rebx_force* f){
    for (const struct rebx_node* n = rebx->additional_forces; n != NULL; n = n->next){
        if (n->object == f) return 1;
    }
    return 0;
}

/* 0 if the Hill terms attached with this guard still act on the next step of
 * r, else 1 with the reason in msg. */
int rp_guard_problem(const struct rp_guard* g, struct reb_simulation* r, char* msg, size_t n){
    /* REBOUND keeps 255 characters of a message (REB_STRING_SIZE_MAX): each
     * fits, advice included, with integrator names of up to 10 characters
     * (REBOUND's and ringplug's have at most 9). */
    const char* now = r->integrator.name ? r->integrator.name : "";
    static const char* undo = "step refused and undone.";
    if (g->hill_force == NULL){
        if (strcmp(now, "ghill") == 0 || strcmp(now, "ghill_rk4") == 0){
            /* The other (or the same) Hill integrator: REBOUND gave it a new state,
             * without the frequencies; attach names it 'ghill' or 'rk4'. */
            const char* name = strcmp(now, "ghill") == 0 ? "ghill" : "rk4";
            if (strcmp(now, g->integrator) != 0){
                snprintf(msg, n, "ringplug: sim.integrator changed from '%s' to '%s' after "
                         "ringplug.attach, which made a new '%s' state without frequencies: "
                         "%s Set sim.integrator = '%s' again, or ringplug.attach(sim, freqs, "
                         "'%s') anew.", g->integrator, now, now, undo, g->integrator, name);
                return 1;
            }
            if (rp_integrator_token(r) != g->token){
                snprintf(msg, n, "ringplug: sim.integrator = '%s' was selected again after "
                         "ringplug.attach, which made REBOUND reset Omega, kappa and nu2: %s "
                         "Attach the Hill terms anew with ringplug.attach(sim, freqs, '%s').",
                         now, undo, name);
                return 1;
            }
            return 0;
        }
        snprintf(msg, n, "ringplug: sim.integrator was changed from '%s' to '%s' after "
                 "ringplug.attach; '%s' lacks the Hill terms: %s Set sim.integrator = "
                 "'%s' again, or call ringplug.attach(sim, freqs, integrator) anew.",
                 g->integrator, now, now, undo, g->integrator);
        return 1;
    }
    int fit = 0;
    for (size_t i = 0; rp_fit_for_force[i]; i++) fit |= strcmp(now, rp_fit_for_force[i]) == 0;
    if (!fit){
        snprintf(msg, n, "ringplug: sim.integrator was changed from '%s' to '%s' after "
                 "ringplug.attach; only ias15 and bs carry the Hill force: %s Set "
                 "sim.integrator = '%s' again, or call ringplug.attach(sim, freqs, "
                 "integrator) anew.", g->integrator, now, undo, g->integrator);
        return 1;
    }
    if (r->extras == NULL || !rp_force_is_listed(r->extras, g->hill_force)){
        snprintf(msg, n, "ringplug: the Hill force was removed from REBOUNDx after "
                 "ringplug.attach: %s Attach the Hill terms anew with ringplug.attach.", undo);
        return 1;
    }
    return 0;
}

/* The names of the objects in a REBOUNDx list (forces, or the operators of
 * steps), ", "-separated in out (size bytes), cut with "..." when they do not fit:
 * REBOUND keeps 255 characters of a message (REB_STRING_SIZE_MAX), and the names
 * get what the advice leaves. */
static void rp_node_names(const struct rebx_node* list, int steps, char* out, size_t size){
    out[0] = '\0';
    size_t used = 0;
    for (const struct rebx_node* nd = list; nd; nd = nd->next){
        const char* name = NULL;
        if (steps){
            const struct rebx_step* st = nd->object;
            name = st && st->operator ? st->operator->name : NULL;
        } else {
            const struct rebx_force* f = nd->object;
            name = f ? f->name : NULL;
        }
        const int w = snprintf(out + used, size - used, "%s%s", used ? ", " : "",
                               name ? name : "?");
        if (w < 0 || (size_t)w >= size - used){
            strcpy(out + size - 4, "...");
            break;
        }
        used += (size_t)w;
    }
}

static int rp_forces_detached(const struct reb_simulation* r, char* msg, size_t n){
    if (r->additional_forces == rebx_additional_forces) return 0;
    const struct rebx_extras* rebx = r->extras;
    if (rebx == NULL || rebx->additional_forces == NULL) return 0;
    char names[38];
    rp_node_names(rebx->additional_forces, 0, names, sizeof names);
    snprintf(msg, n, "ringplug: sim.additional_forces was replaced after attach, dropping "
             "REBOUNDx's forces (%s): step refused. Add your force as a REBOUNDx force "
             "instead (ringplug.extras_for(sim): create_force, add_force; README, REBOUNDx).",
             names);
    return 1;
}

int rp_walks_replaced(const struct reb_simulation* r, char* msg, size_t n){
    const struct rebx_extras* rebx = r->extras;
    if (rebx == NULL) return 0;
    const char* which = NULL;
    const struct rebx_node* list = NULL;
    if (rebx->pre_timestep_modifications != NULL
        && r->pre_timestep_modifications != rebx_pre_timestep_modifications){
        which = "pre";
        list = rebx->pre_timestep_modifications;
    } else if (rebx->post_timestep_modifications != NULL
               && r->post_timestep_modifications != rebx_post_timestep_modifications){
        which = "post";
        list = rebx->post_timestep_modifications;
    }
    if (which == NULL) return 0;
    char names[40];
    rp_node_names(list, 1, names, sizeof names);
    snprintf(msg, n, "ringplug: sim.%s_timestep_modifications was replaced after attach, "
             "dropping REBOUNDx's operators (%s): stopped. Add yours as a REBOUNDx "
             "operator (ringplug.extras_for(sim): create_operator, add_operator; README).",
             which, names);
    return 1;
}

static struct rp_guard* rp_guard_of(struct reb_simulation* r, struct rebx_operator* op){
    return r->extras ? rebx_get_param(r->extras, op->ap, RP_PARAM_STATE) : NULL;
}

static void rp_guard_start(struct reb_simulation* r, struct rebx_operator* op, const double dt){
    struct rp_guard* g = rp_guard_of(r, op);
    if (g == NULL) return;
    char msg[768];
    if (!rp_guard_problem(g, r, msg, sizeof msg) && !rp_forces_detached(r, msg, sizeof msg)){
        return;
    }
    /* REBOUND's steps() goes on stepping after an error; report it once. */
    if (r->status != REB_STATUS_GENERIC_ERROR) reb_simulation_error(r, msg);
    r->status = REB_STATUS_GENERIC_ERROR;
    free(g->saved);
    g->saved = NULL;
    g->N_saved = r->N;
    g->t_saved = r->t;
    g->steps_saved = r->steps_done;
    if (r->N){
        g->saved = malloc(r->N*sizeof(struct reb_particle));
        if (g->saved) memcpy(g->saved, r->particles, r->N*sizeof(struct reb_particle));
    }
    g->tripped = 1;
}

static void rp_guard_end(struct reb_simulation* r, struct rebx_operator* op, const double dt){
    struct rp_guard* g = rp_guard_of(r, op);
    if (g == NULL || !g->tripped) return;
    if (g->saved && r->N == g->N_saved){
        memcpy(r->particles, g->saved, r->N*sizeof(struct reb_particle));
    }
    r->t = g->t_saved;
    /* REBOUND counts the step after the post-timestep operators. */
    r->steps_done = g->steps_saved - 1;
    free(g->saved);
    g->saved = NULL;
    g->tripped = 0;
}

int rp_guard_is_end(const struct rebx_operator* op){
    return op != NULL && op->step_function == rp_guard_end;
}

int rp_guard_is_start(const struct rebx_operator* op){
    return op != NULL && op->step_function == rp_guard_start;
}

static void rp_guard_free(void* p){
    struct rp_guard* g = p;
    if (--g->references > 0) return;
    free(g->saved);
    free(g);
}

static void rp_guard_free_operator(struct rebx_extras* rebx, struct rebx_operator* const op){
    struct rp_guard* g = rebx_get_param(rebx, op->ap, RP_PARAM_STATE);
    if (g) rp_guard_free(g);
}

/* Set up the two guard operators (created by rebx_create_operator) for Hill
 * terms carried by `integrator` (REBOUND's name): by ghill/ghill_rk4 when
 * `hill_force` is NULL (the guard then stamps the integrator's state with a
 * token, its own address), else by that REBOUNDx force.  Returns the guard, or
 * NULL. */
struct rp_guard* rp_guard_setup(struct rebx_extras* rebx, struct rebx_operator* start,
                                struct rebx_operator* end, const char* integrator,
                                const struct rebx_force* hill_force){
    if (rebx == NULL || start == NULL || end == NULL || integrator == NULL
        || strlen(integrator) >= RP_NAME_MAX){
        return NULL;
    }
    struct rp_guard* g = calloc(1, sizeof(*g));
    if (g == NULL) return NULL;
    g->head.free_state = rp_guard_free;
    g->references = 2;
    strcpy(g->integrator, integrator);
    g->hill_force = hill_force;
    if (hill_force == NULL){
        g->token = (uint64_t)(uintptr_t)g;
        if (rp_integrator_set_token(rebx->sim, g->token, rebx) != 0){
            free(g);
            return NULL;
        }
    }
    if (rp_operator_pair_setup(rebx, start, end, g, rp_guard_start, rp_guard_end,
                               rp_guard_free_operator) != 0) return NULL;
    return g;
}
