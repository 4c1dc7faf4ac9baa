/**
 * diagnostics.c: the per-particle loops of ringplug's ring diagnostics.
 *
 * The definitions, units and the paper's equation numbers are documented with
 * the Python functions that call these kernels (ringplug/diagnostics.py); this
 * file only finds neighbours and sums.  SI units: m, m/s, kg, N.
 *
 * Both kernels visit, for every particle k, every particle j closer than a
 * radius R to k, taking j from the shear-periodic copy of the box nearest to k.
 * The copy of the box displaced by sx*Lx in x (sx = -1, 0, +1) is displaced by
 * sx*slip in y, slip = Psi Lx t wrapped into [-Ly/2, Ly/2) (REBOUND's shear
 * boundary, boundary.c offsetp1), and is periodic in y with period Ly.  z is
 * not periodic here: a ring particle never comes within R of REBOUND's z faces.
 * Requiring Lx >= 2R and Ly >= 2R makes that nearest copy unique.
 *
 * Neighbours are found with the cell grid of dgrid.h over the whole box
 * (cells at least R/2 wide, a stencil of two cells on each side, built per
 * call: no state outlives a call, nothing global).  Particles a little
 * outside the box (REBOUND wraps them only after a step) are put into the edge
 * cells, which stays exact because distances are always recomputed.
 *
 * Threads: the default setting of threads.h (OMP_NUM_THREADS, else one).
 * Each particle's own results are written by one thread; the sums over pairs
 * are taken per fixed block of particles, then over the blocks in order, so
 * any thread count gives the same bits.
 *
 * Functions return 0, RP_DIAG_EBADARG for arguments out of range or
 * RP_DIAG_ENOMEM when memory runs out; outputs are then unspecified.
 */
#include <math.h>
#include <stdlib.h>
#include "dgrid.h"
#include "threads.h"

#define RP_DIAG_EBADARG (-2)
#define RP_DIAG_ENOMEM RP_DGRID_ENOMEM
#define RP_DIAG_BLOCK 512   /* particles per block of the pair sums (fixed: see above) */

int rp_diag_rve_dispersion(int n, const double* x, const double* y, const double* z,
                           const double* v1, const double* v2, const double* v3,
                           double Lx, double Ly, double slip, double radius,
                           double* c, int* count);
int rp_diag_gravity_stress(int n, const double* x, const double* y, const double* z,
                           const double* m, double Lx, double Ly, double slip,
                           double cutoff, double G, double* virial,
                           double* Fz_across_z0, double* Fx_across_x0);
int rp_diag_box_moments(int n, const double* v1, const double* v2, const double* v3,
                        const double* z, double* out);

static int rp_diag_bad_box(int n, double Lx, double Ly, double slip, double radius){
    if (n < 0) return 1;
    if (!(isfinite(Lx) && isfinite(Ly) && isfinite(slip) && isfinite(radius))) return 1;
    if (!(radius > 0.) || Lx < 2.*radius || Ly < 2.*radius) return 1;
    return 0;
}

/* The image shifts sx for which copies of the box can hold neighbours of a
 * particle at x: 0 always, -1/+1 near the faces. */
static int rp_diag_shifts(double x, double Lx, double radius, int* sx){
    int ns = 0;
    sx[ns++] = 0;
    if (x > 0.5*Lx - radius) sx[ns++] = 1;    /* neighbours in the +x copy */
    if (x < -0.5*Lx + radius) sx[ns++] = -1;
    return ns;
}

/**
 * Local velocity dispersion in a sphere of radius `radius` around each particle
 * (the representative volume element of the paper's eq. C.1).
 *
 * v1, v2, v3 are the effective velocities (x', y' - Psi x, z'), identical for a
 * particle and all its images, so only positions need the images.  For each
 * particle k, over the n_k particles i of its sphere (k itself included):
 *     c[3k + a] = sqrt( <(v_a(i) - <v_a>_k)^2>_k ),  count[k] = n_k,
 * with <.>_k the plain mean over the sphere (divided by n_k, as the paper).
 * Sums are taken relative to v(k) so that the difference of squares does not
 * cancel.
 */
int rp_diag_rve_dispersion(int n, const double* x, const double* y, const double* z,
                           const double* v1, const double* v2, const double* v3,
                           double Lx, double Ly, double slip, double radius,
                           double* c, int* count){
    if (rp_diag_bad_box(n, Lx, Ly, slip, radius)) return RP_DIAG_EBADARG;
    struct rp_dgrid g;
    const int err = rp_dgrid_build(&g, n, x, y, Lx, Ly, radius);
    if (err) return err;
    const double R2 = radius*radius;
    const int nt = rp_threads_for(0, (size_t)n);
    #pragma omp parallel for schedule(dynamic, 256) num_threads(nt) if(nt > 1)
    for (int k = 0; k < n; k++){
        double s1[3] = {0., 0., 0.}, s2[3] = {0., 0., 0.};
        int nk = 1;                              /* k itself: difference 0 */
        int sx[3];
        const int ns = rp_diag_shifts(x[k], Lx, radius, sx);
        for (int s = 0; s < ns; s++){
            const double qx = x[k] - sx[s]*Lx, qy = rp_dgrid_wrap_y(&g, y[k] - sx[s]*slip);
            int cells[RP_DGRID_STENCIL];
            const int nc = rp_dgrid_cells_near(&g, qx, qy, cells);
            for (int ic = 0; ic < nc; ic++){
                for (int p = g.start[cells[ic]]; p < g.start[cells[ic] + 1]; p++){
                    const int j = g.order[p];
                    if (j == k && sx[s] == 0) continue;
                    const double dx = qx - x[j];
                    const double dy = rp_dgrid_nearest_dy(&g, qy - y[j]);
                    const double dz = z[k] - z[j];
                    if (dx*dx + dy*dy + dz*dz >= R2) continue;
                    const double d[3] = {v1[j] - v1[k], v2[j] - v2[k], v3[j] - v3[k]};
                    for (int a = 0; a < 3; a++){
                        s1[a] += d[a];
                        s2[a] += d[a]*d[a];
                    }
                    nk++;
                }
            }
        }
        for (int a = 0; a < 3; a++){
            const double mean = s1[a]/nk;
            const double var = s2[a]/nk - mean*mean;
            c[3*k + a] = var > 0. ? sqrt(var) : 0.;
        }
        count[k] = nk;
    }
    rp_dgrid_free(&g);
    return 0;
}

/**
 * Box-wide moments of the effective velocities and of the height: the
 * dispersions hard-sphere codes report (one mean over the whole box) and both
 * thicknesses.  Plain (number) means, divided by n:
 *     out[a]     = <v_a>,                       a = 0, 1, 2
 *     out[3 + a] = <(v_a - <v_a>)^2>,
 *     out[6] = <z>,  out[7] = <z^2>,  out[8] = <(z - <z>)^2>.
 * Two passes (means first, then squared deviations), so a large mean flow does
 * not cancel the dispersion.
 */
int rp_diag_box_moments(int n, const double* v1, const double* v2, const double* v3,
                        const double* z, double* out){
    if (n < 1) return RP_DIAG_EBADARG;
    const double* v[3] = {v1, v2, v3};
    double mean[4] = {0., 0., 0., 0.};
    for (int i = 0; i < n; i++){
        for (int a = 0; a < 3; a++) mean[a] += v[a][i];
        mean[3] += z[i];
    }
    for (int a = 0; a < 4; a++) mean[a] /= n;
    double var[4] = {0., 0., 0., 0.}, z2 = 0.;
    for (int i = 0; i < n; i++){
        for (int a = 0; a < 3; a++){
            const double d = v[a][i] - mean[a];
            var[a] += d*d;
        }
        const double dz = z[i] - mean[3];
        var[3] += dz*dz;
        z2 += z[i]*z[i];
    }
    for (int a = 0; a < 3; a++){
        out[a] = mean[a];
        out[3 + a] = var[a]/n;
    }
    out[6] = mean[3];
    out[7] = z2/n;
    out[8] = var[3]/n;
    return 0;
}

/**
 * Pairwise Newtonian gravity between point masses closer than `cutoff`, summed
 * over pairs (each pair once, through its nearest image):
 *     virial[3a + b] = sum_pairs (r_i - r_j)_a F_ij,b       (N m)
 *     Fz_across_z0   = sum over pairs with z_i >= 0 > z_j of F_ij,z   (N)
 *     Fx_across_x0   = sum over pairs with x_i >= 0 > x_j, not through an
 *                      x face, of F_ij,x                              (N)
 * F_ij = -G m_i m_j (r_i - r_j)/|r_i - r_j|^3 is the force on i by j.  Each
 * pair is visited once: inside the box from its lower index, and through the
 * x faces only from the particle near the +x face (shift +1; the same pair seen
 * from the -x face through shift -1 is skipped).  Coincident particles (zero
 * separation) are skipped.
 */
int rp_diag_gravity_stress(int n, const double* x, const double* y, const double* z,
                           const double* m, double Lx, double Ly, double slip,
                           double cutoff, double G, double* virial,
                           double* Fz_across_z0, double* Fx_across_x0){
    if (rp_diag_bad_box(n, Lx, Ly, slip, cutoff) || !isfinite(G)) return RP_DIAG_EBADARG;
    struct rp_dgrid g;
    const int err = rp_dgrid_build(&g, n, x, y, Lx, Ly, cutoff);
    if (err) return err;
    const double R2 = cutoff*cutoff;
    /* Sums per block of RP_DIAG_BLOCK particles (11 doubles each), then over
     * the blocks in order. */
    const int n_blocks = (n + RP_DIAG_BLOCK - 1)/RP_DIAG_BLOCK;
    double* part = calloc((size_t)(n_blocks > 0 ? n_blocks : 1)*11, sizeof(double));
    if (part == NULL){
        rp_dgrid_free(&g);
        return RP_DIAG_ENOMEM;
    }
    const int nt = rp_threads_for(0, (size_t)n);
    #pragma omp parallel for schedule(dynamic, 1) num_threads(nt) if(nt > 1)
    for (int blk = 0; blk < n_blocks; blk++){
        double W[9] = {0., 0., 0., 0., 0., 0., 0., 0., 0.};
        double fz = 0., fx = 0.;
        const int k_end = n - blk*RP_DIAG_BLOCK < RP_DIAG_BLOCK ? n : (blk + 1)*RP_DIAG_BLOCK;
        for (int k = blk*RP_DIAG_BLOCK; k < k_end; k++){
            int sx[3];
            const int ns = rp_diag_shifts(x[k], Lx, cutoff, sx);
            for (int s = 0; s < ns; s++){
                if (sx[s] < 0) continue;   /* that pair is visited from its +x partner */
                const double qx = x[k] - sx[s]*Lx, qy = rp_dgrid_wrap_y(&g, y[k] - sx[s]*slip);
                int cells[RP_DGRID_STENCIL];
                const int nc = rp_dgrid_cells_near(&g, qx, qy, cells);
                for (int ic = 0; ic < nc; ic++){
                    for (int p = g.start[cells[ic]]; p < g.start[cells[ic] + 1]; p++){
                        const int j = g.order[p];
                        if (sx[s] == 0 && j <= k) continue;
                        const double d[3] = {qx - x[j], rp_dgrid_nearest_dy(&g, qy - y[j]),
                                             z[k] - z[j]};
                        const double r2 = d[0]*d[0] + d[1]*d[1] + d[2]*d[2];
                        if (r2 >= R2 || !(r2 > 0.)) continue;
                        const double f = -G*m[k]*m[j]/(r2*sqrt(r2));   /* force on k: f d */
                        for (int a = 0; a < 3; a++){
                            for (int b = 0; b < 3; b++) W[3*a + b] += d[a]*f*d[b];
                        }
                        /* on the upper (outer) member by the lower (inner) one */
                        if (z[k] >= 0. && z[j] < 0.) fz += f*d[2];
                        else if (z[j] >= 0. && z[k] < 0.) fz -= f*d[2];
                        if (sx[s] == 0){
                            if (x[k] >= 0. && x[j] < 0.) fx += f*d[0];
                            else if (x[j] >= 0. && x[k] < 0.) fx -= f*d[0];
                        }
                    }
                }
            }
        }
        double* pb = part + 11*(size_t)blk;
        for (int a = 0; a < 9; a++) pb[a] = W[a];
        pb[9] = fz;
        pb[10] = fx;
    }
    double W[9] = {0., 0., 0., 0., 0., 0., 0., 0., 0.};
    double fz = 0., fx = 0.;
    for (int blk = 0; blk < n_blocks; blk++){
        const double* pb = part + 11*(size_t)blk;
        for (int a = 0; a < 9; a++) W[a] += pb[a];
        fz += pb[9];
        fx += pb[10];
    }
    free(part);
    for (int a = 0; a < 9; a++) virial[a] = W[a];
    *Fz_across_z0 = fz;
    *Fx_across_x0 = fx;
    rp_dgrid_free(&g);
    return 0;
}
