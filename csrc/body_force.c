/**
 * body_force.c: the exterior gravity of an axisymmetric central body as a
 * REBOUNDx force, for global orbits that check the local frequencies.
 *
 * The body sits fixed at the origin with its symmetry axis along z and pulls
 * every particle of the simulation (test particles; nothing pulls back).  Use it
 * with sim.gravity = "none" and no particle for the body.  Two bodies:
 *
 *   multipole   Phi = -GM/rho [1 - sum_n J_2n (R/rho)^2n P_2n(mu)], mu = z/rho.
 *               With s = R/rho and P'_{l+1} = mu P'_l + (l+1) P_l:
 *                 a = -GM/rho^2 { rho_hat [1 - sum J_l s^l P'_{l+1}(mu)]
 *                                 + z_hat  sum J_l s^l P'_l(mu) }     (l = 2n)
 *               P_l by Bonnet's recurrence, P'_{l+1} = P'_{l-1} + (2l+1) P_l.
 *   spheroid    the homogeneous spheroid's exact field, exterior and interior:
 *                 a_x,y = -beta theta C(g)/q^3 (x, y),  a_z = -2 beta theta B(g)/q^3 z
 *               (in units of a_r: lambda the largest root of
 *                lambda^2 + lambda (1 + theta^2 - R^2 - Z^2) + theta^2 (1 - R^2) - Z^2 = 0,
 *                0 inside; q^2 = theta^2 + lambda, g = (1 - theta^2)/q^2, and A, B, C
 *                the elementary integrals of ringplug.body._shape_functions, series
 *                for |g| < 0.1).
 *
 * Parameters (set once by the setup functions, read by rp_body_force_*):
 *   multipole: GM (double, m^3/s^2, > 0), R (double, m, > 0), n (int, >= 0),
 *              J (n doubles, dimensionless: J_2, J_4, ...)
 *   spheroid:  beta = 2 pi G rho (double, 1/s^2, > 0), a_r (double, m, > 0),
 *              theta = a_z/a_r (double, > 0)
 * A particle at the origin (or inside the reference sphere of a multipole, where
 * the series does not hold) stops the integration with a REBOUND error.
 */
#include <math.h>
#include <stdlib.h>
#include "ringplug.h"

enum rp_body_kind { RP_BODY_MULTIPOLE = 1, RP_BODY_SPHEROID = 2 };

struct rp_body_force {
    struct rp_force_head head;
    int kind;             /* enum rp_body_kind */
    double GM, R;         /* multipole: m^3/s^2, m */
    double beta, a_r;     /* spheroid: 1/s^2, m */
    double theta, e2;     /* spheroid: a_z/a_r, 1 - theta^2 */
    int n;                /* multipole: number of J's */
    double J[];           /* multipole: J_2, J_4, ..., J_2n */
};

/* Returns 0, or -1 inside the multipole's reference sphere / at the origin. */
static int rp_multipole_accel(const struct rp_body_force* s, double x, double y, double z,
                              double* a){
    const double rho2 = x*x + y*y + z*z;
    const double rho = sqrt(rho2);
    if (!(rho > s->R)) return -1;
    const double mu = z/rho;
    const double sr = s->R/rho;
    double p0 = 1., p1 = mu;      /* P_{l-1}, P_l */
    double d0 = 0., d1 = 1.;      /* P'_{l-1}, P'_l */
    double sl = sr;               /* (R/rho)^l */
    double sum_r = 0., sum_z = 0.;
    for (int l = 1; l <= 2*s->n; l++){
        const double p2 = ((2*l + 1)*mu*p1 - l*p0)/(l + 1);
        const double d2 = d0 + (2*l + 1)*p1;
        if (l % 2 == 0){
            const double Js = s->J[l/2 - 1]*sl;
            sum_r += Js*d2;
            sum_z += Js*d1;
        }
        p0 = p1; p1 = p2; d0 = d1; d1 = d2;
        sl *= sr;
    }
    const double f = -s->GM/rho2;
    const double radial = f*(1. - sum_r)/rho;
    a[0] = radial*x;
    a[1] = radial*y;
    a[2] = radial*z + f*sum_z;
    return 0;
}

/* The series of B = sum (-g)^n/(2n+3) and C = sum (-g)^n (2n+2)/(2n+3), 24 terms
 * (< 1e-24 for |g| < 0.1), used where the closed forms cancel. */
static void rp_series_BC(double g, double* B, double* C){
    double b = 0., c = 0.;
    for (int n = 23; n >= 0; n--){
        b = b*(-g) + 1./(2.*n + 3.);
        c = c*(-g) + (2.*n + 2.)/(2.*n + 3.);
    }
    *B = b;
    *C = c;
}

static int rp_spheroid_accel(const struct rp_body_force* s, double x, double y, double z,
                             double* a){
    const double ar = s->a_r, th = s->theta, t2 = th*th;
    const double R2 = (x*x + y*y)/(ar*ar);
    const double Z2 = z*z/(ar*ar);
    if (R2 + Z2 == 0.){
        a[0] = a[1] = a[2] = 0.;   /* the centre of a homogeneous body */
        return 0;
    }
    const double b = 1. + t2 - R2 - Z2;
    const double c0 = t2*(1. - R2) - Z2;
    double lam = 0.;
    if (c0 < 0.){
        const double disc = sqrt(b*b - 4.*c0);
        lam = b <= 0. ? 0.5*(disc - b) : -2.*c0/(b + disc);
    }
    const double q2 = t2 + lam, q = sqrt(q2), s2 = 1. + lam;
    const double g = s->e2/q2;
    double A, B, C;
    if (fabs(g) < 0.1){
        rp_series_BC(g, &B, &C);
    }else{
        if (g > 0.){
            const double xx = sqrt(s->e2)/q;
            A = atan(xx)/xx;
        }else{
            /* artanh(f/q) without cancellation as f/q -> 1 (very prolate, close in) */
            const double f = sqrt(-s->e2), sp = sqrt(s2);
            A = log1p(f*(q + sp + f)/((q + sp)*sp))/(f/q);
        }
        B = (1. - A)/g;
        C = (A - q2/s2)/g;
    }
    const double q3 = q2*q;
    const double kr = s->beta*th*C/q3;
    const double kz = 2.*s->beta*th*B/q3;
    a[0] = -kr*x;
    a[1] = -kr*y;
    a[2] = -kz*z;
    return 0;
}

/* The acceleration (m/s^2) of the body's field at (x, y, z) (m); 0 or -1 as above. */
int rp_body_force_acceleration(const struct rp_body_force* s, double x, double y, double z,
                               double* a){
    if (s == NULL) return -1;
    return s->kind == RP_BODY_MULTIPOLE ? rp_multipole_accel(s, x, y, z, a)
                                        : rp_spheroid_accel(s, x, y, z, a);
}

static void rp_body_force_update(struct reb_simulation* const r, struct rebx_force* const force,
                                 struct reb_particle* const ps, const int N){
    const struct rp_body_force* s = rp_force_state(r, force);
    for (int i = 0; i < N; i++){
        double a[3];
        if (rp_body_force_acceleration(s, ps[i].x, ps[i].y, ps[i].z, a) != 0){
            rp_fail(r, "ringplug: a particle entered the central body's "
                       "reference sphere (or its state is missing)");
            return;
        }
        ps[i].ax += a[0];
        ps[i].ay += a[1];
        ps[i].az += a[2];
    }
}

static struct rp_body_force* rp_body_force_attach(struct rebx_extras* rebx,
                                                  struct rebx_force* force,
                                                  struct rp_body_force* s){
    if (rp_force_setup(rebx, force, &s->head, rp_body_force_update, 0) != 0){
        free(s);
        return NULL;
    }
    return s;
}

/* Turn a REBOUNDx force into a multipole body's field; returns its state or NULL. */
struct rp_body_force* rp_body_force_setup_multipole(struct rebx_extras* rebx,
                                                    struct rebx_force* force, double GM,
                                                    double R, int n, const double* J){
    if (!(GM > 0.) || !(R > 0.) || n < 0 || (n > 0 && J == NULL)) return NULL;
    struct rp_body_force* s = calloc(1, sizeof(*s) + (size_t)n*sizeof(double));
    if (s == NULL) return NULL;
    s->kind = RP_BODY_MULTIPOLE;
    s->GM = GM;
    s->R = R;
    s->n = n;
    for (int i = 0; i < n; i++) s->J[i] = J[i];
    return rp_body_force_attach(rebx, force, s);
}

/* Turn a REBOUNDx force into a homogeneous spheroid's field; returns its state or NULL. */
struct rp_body_force* rp_body_force_setup_spheroid(struct rebx_extras* rebx,
                                                   struct rebx_force* force, double beta,
                                                   double a_r, double theta){
    if (!(beta > 0.) || !(a_r > 0.) || !(theta > 0.)) return NULL;
    struct rp_body_force* s = calloc(1, sizeof(*s));
    if (s == NULL) return NULL;
    s->kind = RP_BODY_SPHEROID;
    s->beta = beta;
    s->a_r = a_r;
    s->theta = theta;
    s->e2 = (1. - theta)*(1. + theta);
    return rp_body_force_attach(rebx, force, s);
}
