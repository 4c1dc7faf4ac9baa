/**
 * common.c: the helpers every ringplug C file shares: error reporting, the
 * registration of the state parameter with REBOUNDx, and the liveness check of
 * a state that Python handles hold.
 */
#include <stdarg.h>
#include <stdio.h>
#include "ringplug.h"

/* REBOUNDx exports this lookup but does not declare it in reboundx.h. */
enum rebx_param_type rebx_get_type(struct rebx_extras* const rebx, const char* name);

void rp_fail(struct reb_simulation* r, const char* fmt, ...){
    char msg[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    reb_simulation_error(r, msg);
    r->status = REB_STATUS_GENERIC_ERROR;
}

void rp_state_param_set(struct rebx_extras* rebx, struct rebx_node** ap, void* state){
    if (rebx_get_type(rebx, RP_PARAM_STATE) == REBX_TYPE_NONE){
        rebx_register_param(rebx, RP_PARAM_STATE, REBX_TYPE_POINTER);
    }
    rebx_set_param_pointer(rebx, ap, RP_PARAM_STATE, state);
}

/* The state parameter of a live force's or operator's parameters, or NULL. */
static const void* rp_state_of(struct rebx_extras* rebx, struct rebx_node* ap){
    return ap ? rebx_get_param(rebx, ap, RP_PARAM_STATE) : NULL;
}

int rp_state_alive(struct rebx_extras* rebx, const void* state, uint64_t token){
    if (rebx == NULL || state == NULL) return 0;
    for (struct rebx_node* n = rebx->allocated_forces; n != NULL; n = n->next){
        const struct rebx_force* f = n->object;
        if (f && rp_state_of(rebx, f->ap) == state){
            return ((const struct rp_force_head*)state)->token == token;
        }
    }
    for (struct rebx_node* n = rebx->allocated_operators; n != NULL; n = n->next){
        const struct rebx_operator* op = n->object;
        if (op && rp_state_of(rebx, op->ap) == state){
            return ((const struct rp_force_head*)state)->token == token;
        }
    }
    return 0;
}

/* Stamp a state with the token of the Python handle that holds it. */
void rp_state_set_token(void* state, uint64_t token){
    if (state) ((struct rp_force_head*)state)->token = token;
}

int rp_operator_pair_setup(struct rebx_extras* rebx, struct rebx_operator* start,
                           struct rebx_operator* end, void* state,
                           void (*start_step)(struct reb_simulation*, struct rebx_operator*, double),
                           void (*end_step)(struct reb_simulation*, struct rebx_operator*, double),
                           void (*free_operator)(struct rebx_extras*, struct rebx_operator* const)){
    rp_state_param_set(rebx, &start->ap, state);
    rp_state_param_set(rebx, &end->ap, state);
    start->operator_type = REBX_OPERATOR_RECORDER;
    end->operator_type = REBX_OPERATOR_RECORDER;
    start->step_function = start_step;
    end->step_function = end_step;
    start->free_memory = free_operator;
    end->free_memory = free_operator;
    if (!rebx_add_operator_step(rebx, start, 1., REBX_TIMING_PRE)) return -1;
    if (!rebx_add_operator_step(rebx, end, 1., REBX_TIMING_POST)) return -1;
    return 0;
}
