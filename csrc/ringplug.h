/**
 * ringplug.h: the small types shared by ringplug's C files.
 *
 * ringplug keeps its state in its own structs (never in globals), reached from
 * REBOUND through the integrator state (`r->integrator.state`) or through a
 * REBOUNDx force's pointer parameter.  SI units throughout.
 */
#ifndef RINGPLUG_H
#define RINGPLUG_H

#include "rebound.h"
#include "reboundx.h"

/* Frequencies of the central body at the guiding centre (rad/s).
 * nu2 is the vertical stiffness nu^2 (rad^2/s^2); it may be negative for a
 * vertically unstable equatorial plane, which the exact flow handles. */
struct rp_hill {
    double Omega;   /* circular frequency, > 0 */
    double kappa;   /* epicyclic frequency, > 0 */
    double nu2;     /* vertical frequency squared, any sign */
};

/* Name of the REBOUNDx pointer parameter that carries a struct rp_hill or a
 * struct rp_contacts to its force. */
#define RP_PARAM_STATE "ringplug_state"

/* First member of every force state carried by RP_PARAM_STATE. */
struct rp_force_head {
    void (*free_state)(void* state);   /* NULL: the state is one malloc'd block */
};

/* Set up a REBOUNDx force created by rebx_create_force to call `update` with
 * `state` (rebx_force.c).  Returns 0 on success. */
int rp_force_setup(struct rebx_extras* rebx, struct rebx_force* force,
                   struct rp_force_head* state,
                   void (*update)(struct reb_simulation* const, struct rebx_force* const,
                                  struct reb_particle* const, const int),
                   int velocity_dependent);
/* The state of a force set up by rp_force_setup. */
void* rp_force_state(struct reb_simulation* const r, struct rebx_force* const force);

/* Shear rate Psi = (kappa^2 - 4 Omega^2)/(2 Omega): a guiding centre at x moves
 * along y at Psi*x. */
static inline double rp_hill_Psi(const struct rp_hill* h){
    return (h->kappa*h->kappa - 4.*h->Omega*h->Omega)/(2.*h->Omega);
}

/* 0 if the frequencies define a shearing sheet (finite, Omega > 0, kappa > 0). */
int rp_hill_invalid(const struct rp_hill* h);

/* The Hill acceleration (without forces) of a particle at (x, v). */
static inline void rp_hill_accel(const struct rp_hill* h, const struct reb_particle* p,
                                 double* ax, double* ay, double* az){
    const double k2 = h->kappa*h->kappa;
    const double O = h->Omega;
    *ax = 2.*O*p->vy - (k2 - 4.*O*O)*p->x;
    *ay = -2.*O*p->vx;
    *az = -h->nu2*p->z;
}

/* ringplug's own integrators ("ghill", "ghill_rk4"), hill.c.  NULL/0/-1 when
 * the simulation's integrator is another one. */
struct rp_hill* rp_integrator_hill(struct reb_simulation* r);
uint64_t rp_integrator_token(struct reb_simulation* r);
int rp_integrator_set_token(struct reb_simulation* r, uint64_t token, const void* extras);
const char* rp_integrator_record(struct reb_simulation* r);
int rp_integrator_set_record(struct reb_simulation* r, const char* record);

/* REBOUNDx operators under ringplug's integrators (compose.c): give every
 * updater operator that REBOUNDx left without a step (it does so for
 * integrators it does not know) half a step before and half after each step.
 * Called at the start of a ghill/ghill_rk4 step; returns 0, or -1 after
 * reporting an error. */
int rp_operators_adopt(struct reb_simulation* r);

#endif
