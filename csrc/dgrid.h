/**
 * dgrid.h: the per-call cell grid over (x, y) of ringplug's long-range pair
 * kernels (the diagnostics of diagnostics.c and the cut-off self-gravity of
 * gravity.c).  The contacts' short-range grid is grid.c.
 *
 * The grid covers a rectangle [x0, x0 + Wx] x [y0, y0 + Wy] with cells at
 * least R/RP_DGRID_REACH wide, so that every particle closer than R to a point
 * lies in the (2 reach + 1)^2 stencil of cells around it.  y is periodic with
 * period Wy (the box's Ly) or not; x is never periodic: the kernels visit the
 * shear-periodic x images explicitly.  Particles (or query points) outside the
 * rectangle are put into the edge cells: the cell index is a clamped floor,
 * which never moves two points further apart in cells, so the stencil stays
 * exact because distances are always recomputed.
 *
 * The grid is built per call (no state outlives a call, nothing global): a
 * counting sort of the particles by cell, O(n + cells).  A radius much smaller
 * than the rectangle would make far more cells than particles; the cells are
 * then made coarser (still exact, only slower to scan), at most 2n + 64 cells.
 * Callers that want the cost independent of how empty their box is pass the
 * particles' own extent as the rectangle (gravity.c does, in x).
 */
#ifndef RP_DGRID_H
#define RP_DGRID_H

#include <math.h>
#include <stdlib.h>

/* Cells are R/RP_DGRID_REACH wide: a (2 reach + 1)^2 stencil covers 6.25 R^2
 * for reach 2 against 9 R^2 for reach 1 (fewer distance checks). */
#define RP_DGRID_REACH 2
#define RP_DGRID_STENCIL ((2*RP_DGRID_REACH + 1)*(2*RP_DGRID_REACH + 1))
#define RP_DGRID_ENOMEM (-1)

/* Particles sorted by (x, y) cell: the members of cell i are
 * order[start[i]] ... order[start[i+1]-1], cell i = ix*ny + iy. */
struct rp_dgrid {
    int nx, ny;
    int periodic_y;
    double x0, y0;     /* lower corner of the rectangle (m) */
    double Lx, Ly;     /* its sides (m); Ly is the y period when periodic_y */
    double invLy, hx, hy;
    int* start;   /* nx*ny + 1 */
    int* order;   /* n */
};

static inline int rp_dgrid_cell_x(const struct rp_dgrid* g, double x){
    const double f = floor((x - g->x0)/g->hx);
    if (!(f >= 0.)) return 0;                 /* also NaN: distances then never match */
    if (f >= (double)g->nx) return g->nx - 1;
    return (int)f;
}

static inline int rp_dgrid_cell_y(const struct rp_dgrid* g, double y){
    double u = y - g->y0;
    if (g->periodic_y) u -= g->Ly*floor(u*g->invLy);   /* periodic: into [0, Ly) */
    const double f = floor(u/g->hy);
    if (!(f >= 0.)) return 0;
    if (f >= (double)g->ny) return g->ny - 1;
    return (int)f;
}

/* y wrapped into [-Ly/2, Ly/2) (periodic grids centred on y = 0). */
static inline double rp_dgrid_wrap_y(const struct rp_dgrid* g, double y){
    return y - g->Ly*floor(y*g->invLy + 0.5);
}

/* The y separation through the nearest y image, for a query point wrapped into
 * the box and a particle at most a little outside it (one wrap suffices). */
static inline double rp_dgrid_nearest_dy(const struct rp_dgrid* g, double dy){
    if (dy > 0.5*g->Ly) return dy - g->Ly;
    if (dy < -0.5*g->Ly) return dy + g->Ly;
    return dy;
}

static inline void rp_dgrid_free(struct rp_dgrid* g){
    free(g->start);
    free(g->order);
    g->start = NULL;
    g->order = NULL;
}

/* Build the grid of the n particles (x, y) over the rectangle of lower corner
 * (x0, y0) and sides Wx, Wy >= 0 (m) with nx x ny >= 1 cells.  Returns 0 or
 * RP_DGRID_ENOMEM (nothing is then allocated). */
static inline int rp_dgrid_build_cells(struct rp_dgrid* g, int n, const double* x,
                                       const double* y, double x0, double Wx, double y0,
                                       double Wy, int periodic_y, int nx, int ny,
                                       double radius){
    g->nx = nx < 1 ? 1 : nx;
    g->ny = ny < 1 ? 1 : ny;
    g->periodic_y = periodic_y;
    g->x0 = x0;
    g->y0 = y0;
    g->Lx = Wx;
    g->Ly = Wy;
    g->invLy = Wy > 0. ? 1./Wy : 0.;
    /* One cell along a side holds everything: any positive width will do. */
    g->hx = g->nx > 1 ? Wx/g->nx : (Wx > 0. ? Wx : radius);
    g->hy = g->ny > 1 ? Wy/g->ny : (Wy > 0. ? Wy : radius);
    const int ncell = g->nx*g->ny;
    g->start = calloc((size_t)ncell + 1, sizeof(int));
    g->order = malloc((size_t)(n > 0 ? n : 1)*sizeof(int));
    int* cell = malloc((size_t)(n > 0 ? n : 1)*sizeof(int));
    int* fill = malloc((size_t)ncell*sizeof(int));
    if (!g->start || !g->order || !cell || !fill){
        free(cell);
        free(fill);
        rp_dgrid_free(g);
        return RP_DGRID_ENOMEM;
    }
    for (int i = 0; i < n; i++){   /* counting sort by cell */
        cell[i] = rp_dgrid_cell_x(g, x[i])*g->ny + rp_dgrid_cell_y(g, y[i]);
        g->start[cell[i] + 1]++;
    }
    for (int c = 0; c < ncell; c++) g->start[c + 1] += g->start[c];
    for (int c = 0; c < ncell; c++) fill[c] = g->start[c];
    for (int i = 0; i < n; i++) g->order[fill[cell[i]]++] = i;
    free(fill);
    free(cell);
    return 0;
}

/* Cell counts along sides Wx, Wy for cells at least radius/reach wide (m),
 * at most 2n + 64 cells (coarser cells then: still exact, only slower to scan). */
static inline void rp_dgrid_counts(int n, double Wx, double Wy, double radius, int reach,
                                   int* nx_out, int* ny_out){
    double nx = floor(reach*Wx/radius), ny = floor(reach*Wy/radius);
    if (!(nx >= 1.)) nx = 1.;
    if (!(ny >= 1.)) ny = 1.;
    const double most = 2.*(double)n + 64.;
    if (nx*ny > most){
        const double s = sqrt(nx*ny/most);
        nx = floor(nx/s);
        ny = floor(ny/s);
    }
    *nx_out = nx < 1. ? 1 : (int)nx;
    *ny_out = ny < 1. ? 1 : (int)ny;
}

/* Build the grid of the n particles (x, y) over the rectangle of lower corner
 * (x0, y0) and sides Wx, Wy >= 0 (m), for neighbours closer than `radius`
 * (cells at least radius/RP_DGRID_REACH wide).  Returns 0 or RP_DGRID_ENOMEM
 * (nothing is then allocated). */
static inline int rp_dgrid_build_rect(struct rp_dgrid* g, int n, const double* x,
                                      const double* y, double x0, double Wx, double y0,
                                      double Wy, int periodic_y, double radius){
    int nx, ny;
    rp_dgrid_counts(n, Wx, Wy, radius, RP_DGRID_REACH, &nx, &ny);
    return rp_dgrid_build_cells(g, n, x, y, x0, Wx, y0, Wy, periodic_y, nx, ny, radius);
}

/* The grid over a whole periodic box Lx x Ly centred on 0 (y periodic). */
static inline int rp_dgrid_build(struct rp_dgrid* g, int n, const double* x, const double* y,
                                 double Lx, double Ly, double radius){
    return rp_dgrid_build_rect(g, n, x, y, -0.5*Lx, Lx, -0.5*Ly, Ly, 1, radius);
}

/* The distinct cells that can hold a particle within R of the point (qx, qy):
 * RP_DGRID_REACH cells on each side, cells being at least R/RP_DGRID_REACH
 * wide, in increasing x column and, within a column, in the order
 * cy - reach ... cy + reach (wrapped when y is periodic).  The stencil is
 * symmetric: cell b is near cell a exactly when a is near b.  Returns how
 * many cells (at most RP_DGRID_STENCIL). */
static inline int rp_dgrid_cells_near(const struct rp_dgrid* g, double qx, double qy, int* cells){
    const int cx = rp_dgrid_cell_x(g, qx), cy = rp_dgrid_cell_y(g, qy);
    const int w = RP_DGRID_REACH;
    int ys[2*RP_DGRID_REACH + 1], nys = 0;
    if (!g->periodic_y){
        for (int j = cy - w; j <= cy + w; j++){
            if (j >= 0 && j < g->ny) ys[nys++] = j;
        }
    }else if (g->ny >= 2*w + 1){
        for (int j = -w; j <= w; j++) ys[nys++] = (cy + j + g->ny) % g->ny;
    }else{
        for (int j = 0; j < g->ny; j++) ys[nys++] = j;   /* few rows: each once */
    }
    int nc = 0;
    for (int ix = cx - w; ix <= cx + w; ix++){
        if (ix < 0 || ix >= g->nx) continue;   /* x is not periodic: images are explicit */
        for (int j = 0; j < nys; j++) cells[nc++] = ix*g->ny + ys[j];
    }
    return nc;
}

#endif
