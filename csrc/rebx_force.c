/**
 * rebx_force.c: how ringplug's C forces hang off REBOUNDx.
 *
 * Every ringplug force (the Hill terms for REBOUND's own integrators, the
 * spring-dashpot contacts, the cut-off gravity) is a REBOUNDx force whose
 * `update_accelerations` is a C function of this library and whose state is a
 * C struct carried by one REBOUNDx pointer parameter (RP_PARAM_STATE).  This is
 * what makes the forces compose with every other REBOUNDx effect: REBOUNDx owns
 * `sim->additional_forces` and calls each force in turn.  The state is looked up
 * once per force evaluation, never per particle, and freed by REBOUNDx through
 * the force's `free_memory` when the force or the simulation goes away: every
 * state struct starts with a struct rp_force_head whose free_state (or free())
 * releases it.
 */
#include <stdlib.h>
#include "ringplug.h"

static void rp_force_free_state(struct rebx_extras* rebx, struct rebx_force* const force){
    struct rp_force_head* head = rebx_get_param(rebx, force->ap, RP_PARAM_STATE);
    if (head == NULL) return;
    if (head->free_state){
        head->free_state(head);
    }else{
        free(head);
    }
}

int rp_force_setup(struct rebx_extras* rebx, struct rebx_force* force,
                   struct rp_force_head* state,
                   void (*update)(struct reb_simulation* const, struct rebx_force* const,
                                  struct reb_particle* const, const int),
                   int velocity_dependent){
    if (rebx == NULL || force == NULL || state == NULL || update == NULL){
        return -1;
    }
    rp_state_param_set(rebx, &force->ap, state);
    force->update_accelerations = update;
    force->force_type = velocity_dependent ? REBX_FORCE_VEL : REBX_FORCE_POS;
    force->free_memory = rp_force_free_state;
    return 0;
}

void* rp_force_state(struct reb_simulation* const r, struct rebx_force* const force){
    return rebx_get_param(r->extras, force->ap, RP_PARAM_STATE);
}
