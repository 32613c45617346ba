/* State-variable-filter bank of the default estimator, the hot loop of mavid.identify.svf.
 *
 * Plain C99, double precision, no allocation: the caller (ctypes, mavid/identify/kernel.py)
 * owns every array. Each filter is the exact recursion the numpy path (lfilter + FIR taps +
 * start correction) evaluates, x[0] = 0 and
 *     x[k+1] = phi x[k] + g_now v[k] + g_next v[k+1],
 * so both agree to rounding; tests compare them.
 */
#include <math.h>
#include <stddef.h>

/* coef layout: phi[4] (row-major), gam[2], ramp[2], B[2], d1, d2, then the input vectors
 * u0[2], u1[2], u2[2] of x[k+1] = phi x[k] + u0 v[k] + u1 v[k+1] + u2 v[k+2] (the delayed
 * input v[k] = u[k - m - 1]; u2 = 0 for a held input, see mavid.lti2.input_vectors) */
enum { PHI = 0, GAM = 4, RAMP = 6, BVEC = 8, D1 = 10, D2 = 11, U0 = 12, U1 = 14, U2 = 16,
       NCOEF = 18 };

int mavid_svf_ncoef(void) { return NCOEF; }

/* Bumped with every change of these functions' meaning: kernel.py refuses another build. */
int mavid_svf_abi(void) { return 3; }

/* The states of x[k+1] = phi x[k] + u0 v[k] + u1 v[k+1] + u2 v[k+2] from x[0] = (x0, x1)
 * into f0 and (unless NULL) f1; v holds nv samples (n or n + 1: u2 v[k+2] only where v has
 * it, the held-input and interpolated-output filters have u2 = 0). */
static void run3(size_t n, const double *phi, const double *v, size_t nv, const double *u0,
                 const double *u1, const double *u2, double x0, double x1, double *f0,
                 double *f1)
{
    const double p11 = phi[0], p12 = phi[1], p21 = phi[2], p22 = phi[3];
    for (size_t k = 0; k < n; ++k) {
        f0[k] = x0;
        if (f1)
            f1[k] = x1;
        if (k + 1 < n) {
            const double a = v[k], b = v[k + 1], c = k + 2 < nv ? v[k + 2] : 0.0;
            const double n0 = p11 * x0 + p12 * x1 + u0[0] * a + u1[0] * b + u2[0] * c;
            const double n1 = p21 * x0 + p22 * x1 + u0[1] * a + u1[1] * b + u2[1] * c;
            x0 = n0;
            x1 = n1;
        }
    }
}

/* (F v, s F v, s^2 F v) of the linearly interpolated signal v. */
void mavid_svf_foh(size_t n, const double *c, const double *v, double *f0, double *f1,
                   double *f2)
{
    const double g_now[2] = {c[GAM] - c[RAMP], c[GAM + 1] - c[RAMP + 1]}, none[2] = {0.0, 0.0};
    run3(n, c + PHI, v, n, g_now, c + RAMP, none, 0.0, 0.0, f0, f1);
    const double d1 = c[D1], d2 = c[D2];
    for (size_t k = 0; k < n; ++k)
        f2[k] = (v[k] - f0[k] - d1 * f1[k]) / d2;
}

/* The regression's columns, each n long in X (7 x n, row-major):
 * -s^2 F y, -s F y, F u_d, F 1, F delta, s F delta, s F u_d; target = F y.
 * y: response, v: the delayed input u[k - m - 1], n + 1 samples. */
void mavid_svf_columns(size_t n, const double *c, const double *y, const double *v,
                       double *X, double *target)
{
    double *c0 = X, *c1 = X + n, *c2 = X + 2 * n, *c3 = X + 3 * n, *c4 = X + 4 * n,
           *c5 = X + 5 * n, *c6 = X + 6 * n;
    /* Four independent recursions in one loop (their latencies overlap), each with exactly
     * the arithmetic of run3 / mavid_svf_foh: y interpolated (F y, s F y, then s^2 F y), the
     * delayed input (F u_d, s F u_d), F 1 (x[k+1] = phi x[k] + gam), F delta (phi^k B). */
    const double p11 = c[PHI], p12 = c[PHI + 1], p21 = c[PHI + 2], p22 = c[PHI + 3];
    const double gy0 = c[GAM] - c[RAMP], gy1 = c[GAM + 1] - c[RAMP + 1];
    const double ry0 = c[RAMP], ry1 = c[RAMP + 1];
    const double a0 = c[U0], a1 = c[U0 + 1], b0 = c[U1], b1 = c[U1 + 1], e0 = c[U2],
                 e1 = c[U2 + 1];
    const double d1 = c[D1], d2 = c[D2];
    double y0 = 0.0, y1 = 0.0, u0 = 0.0, u1 = 0.0;
    double s0 = 0.0, s1 = 0.0, i0 = c[BVEC], i1 = c[BVEC + 1];
    for (size_t k = 0; k < n; ++k) {
        target[k] = y0;
        c1[k] = -y1;
        c0[k] = -((y[k] - y0 - d1 * y1) / d2);
        c2[k] = u0;
        c6[k] = u1;
        c3[k] = s0;
        c4[k] = i0;
        c5[k] = i1;
        if (k + 1 < n) {
            const double ya = y[k], yb = y[k + 1], yc = k + 2 < n ? y[k + 2] : 0.0;
            const double ny0 = p11 * y0 + p12 * y1 + gy0 * ya + ry0 * yb + 0.0 * yc;
            const double ny1 = p21 * y0 + p22 * y1 + gy1 * ya + ry1 * yb + 0.0 * yc;
            const double va = v[k], vb = v[k + 1], vc = k + 2 < n + 1 ? v[k + 2] : 0.0;
            const double nu0 = p11 * u0 + p12 * u1 + a0 * va + b0 * vb + e0 * vc;
            const double nu1 = p21 * u0 + p22 * u1 + a1 * va + b1 * vb + e1 * vc;
            y0 = ny0;
            y1 = ny1;
            u0 = nu0;
            u1 = nu1;
        }
        const double ns0 = p11 * s0 + p12 * s1 + c[GAM], ns1 = p21 * s0 + p22 * s1 + c[GAM + 1];
        const double ni0 = p11 * i0 + p12 * i1, ni1 = p21 * i0 + p22 * i1;
        s0 = ns0;
        s1 = ns1;
        i0 = ni0;
        i1 = ni1;
    }
}

static double dot(size_t n, const double *a, const double *b)
{
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    size_t k = 0;
    for (; k + 4 <= n; k += 4) {
        s0 += a[k] * b[k];
        s1 += a[k + 1] * b[k + 1];
        s2 += a[k + 2] * b[k + 2];
        s3 += a[k + 3] * b[k + 3];
    }
    for (; k < n; ++k)
        s0 += a[k] * b[k];
    return (s0 + s1) + (s2 + s3);
}

/* theta from the sums Z^T X theta = Z^T target, as mavid.identify.srivc.solve_sums: columns
 * scaled by the norms of X's columns, then the elimination of mavid.identify.linsolve
 * (rows scaled by their largest entry, partial pivoting, a pivot <= 1e-12 is singular).
 * X[k, j] is at X[k * xr + j * xc] (strides in elements), likewise Z. p <= 8.
 * Returns 0, or -1 when the sums are singular or not finite. */
int mavid_solve_sums(size_t n, int p, const double *Z, ptrdiff_t zr, ptrdiff_t zc,
                     const double *X, ptrdiff_t xr, ptrdiff_t xc, const double *target,
                     double *theta)
{
    double m[8][9], s[8];
    if (p < 1 || p > 8)
        return -1;
    double ss[8] = {0}, mv[8] = {0}, acc[8][8] = {{0}};
    if (Z == X && zr == 1 && xr == 1 && zc == xc) {  /* least squares: Z^T X symmetric */
        for (int j = 0; j < p; ++j) {
            const double *x = X + j * xc;
            mv[j] = dot(n, x, target);
            for (int i = 0; i <= j; ++i)
                acc[i][j] = acc[j][i] = dot(n, X + i * xc, x);
            ss[j] = acc[j][j];
        }
    } else if (zr == 1 && xr == 1) {  /* contiguous columns: dot products, four partial sums */
        for (int j = 0; j < p; ++j) {
            const double *x = X + j * xc;
            ss[j] = dot(n, x, x);
            mv[j] = dot(n, Z + j * zc, target);
            for (int i = 0; i < p; ++i)
                acc[i][j] = dot(n, Z + i * zc, x);
        }
    } else
    for (size_t k = 0; k < n; ++k) {  /* one pass: the sums, X's column norms, Z^T target */
        double z[8], x[8];
        for (int j = 0; j < p; ++j) {
            z[j] = Z[(ptrdiff_t)k * zr + j * zc];
            x[j] = X[(ptrdiff_t)k * xr + j * xc];
            ss[j] += x[j] * x[j];
            mv[j] += z[j] * target[k];
        }
        for (int i = 0; i < p; ++i)
            for (int j = 0; j < p; ++j)
                acc[i][j] += z[i] * x[j];
    }
    for (int j = 0; j < p; ++j)
        s[j] = ss[j] > 0.0 ? sqrt(ss[j]) : 1.0;
    for (int i = 0; i < p; ++i) {
        for (int j = 0; j < p; ++j)
            m[i][j] = acc[i][j] / (s[i] * s[j]);
        m[i][p] = mv[i] / s[i];
    }
    for (int i = 0; i < p; ++i) {
        double sc = 0.0;
        for (int j = 0; j < p; ++j) {
            if (!isfinite(m[i][j]) || !isfinite(m[i][p]))
                return -1;
            if (fabs(m[i][j]) > sc)
                sc = fabs(m[i][j]);
        }
        if (sc == 0.0)
            return -1;
        for (int j = 0; j <= p; ++j)
            m[i][j] /= sc;
    }
    for (int c = 0; c < p; ++c) {
        int piv = c;
        for (int r = c + 1; r < p; ++r)
            if (fabs(m[r][c]) > fabs(m[piv][c]))
                piv = r;
        if (!(fabs(m[piv][c]) > 1e-12))
            return -1;
        if (piv != c)
            for (int j = 0; j <= p; ++j) {
                const double t = m[c][j];
                m[c][j] = m[piv][j];
                m[piv][j] = t;
            }
        for (int r = c + 1; r < p; ++r) {
            const double f = m[r][c] / m[c][c];
            if (f != 0.0)
                for (int j = c; j <= p; ++j)
                    m[r][j] -= f * m[c][j];
        }
    }
    for (int i = p - 1; i >= 0; --i) {
        double acc = m[i][p];
        for (int j = i + 1; j < p; ++j)
            acc -= m[i][j] * theta[j];
        theta[i] = acc / m[i][i];
    }
    for (int j = 0; j < p; ++j) {
        theta[j] /= s[j];
        if (!isfinite(theta[j]))
            return -1;
    }
    return 0;
}

/* First state of x[k+1] = phi x[k] + u0 v[k] + u1 v[k+1] + u2 v[k+2] from x[0] = (x0, x1)
 * (v: n + 1 samples): the model response of mavid.model.response. */
void mavid_sim3(size_t n, const double *phi, const double *u0, const double *u1,
                const double *u2, const double *v, double x0, double x1, double *y)
{
    run3(n, phi, v, n + 1, u0, u1, u2, x0, x1, y, NULL);
}

/* One SRIVC iteration of mavid.identify.srivc.Problem.srivc_step (its numpy body is the
 * reference): regressors, the at-rest change of coordinates (rest != 0: u - ub and y minus
 * the iterate's equilibrium level), instrument x_hat (from the regressors when the prefilter
 * is exactly 1/A, else xsim, the simulated model output), its filtering, and the solve.
 * X7 (7 x n), target, xhat, f0/f1/f2 (n each) are workspace; Xs, Zs (p x n) and r (n) are
 * the chosen columns, instruments and residual; th (p) the solution, *cost the iterate's
 * output error. Columns used: rest: p1, p2, k, level; else p1, p2, k, bias, c0, c1; then the
 * delay column when free_delay. Returns p, or -1 when the sums are singular. */
int mavid_srivc_step(size_t n, const double *c, const double *y, const double *v,
                     const double *theta, int rest, double ub, const double *xsim,
                     int free_delay, double *X7, double *target, double *xhat, double *f0,
                     double *f1, double *f2, double *Xs, double *Zs, double *r, double *th,
                     double *cost)
{
    mavid_svf_columns(n, c, y, v, X7, target);
    double *c0 = X7, *c1 = X7 + n, *c2 = X7 + 2 * n, *c3 = X7 + 3 * n, *c4 = X7 + 4 * n,
           *c5 = X7 + 5 * n, *c6 = X7 + 6 * n;
    double level = 0.0;
    if (rest) {
        level = theta[2] * ub + theta[3];
        for (size_t k = 0; k < n; ++k) {
            const double s1 = c3[k], g0 = c4[k], g1 = c5[k];
            target[k] -= level * s1;
            c0[k] += level * g1;
            c1[k] += level * g0;
            c2[k] -= ub * s1;
            c3[k] = s1 + theta[1] * g0 + theta[0] * g1;
            c6[k] -= ub * g0;
        }
    }
    double e2 = 0.0;
    for (size_t k = 0; k < n; ++k) {
        double xh;
        if (xsim)
            xh = xsim[k] - level;
        else if (rest)
            xh = c2[k] * theta[2];
        else
            xh = c2[k] * theta[2] + c3[k] * theta[3] + c4[k] * theta[4] + c5[k] * theta[5];
        xhat[k] = xh;
        const double e = y[k] - level - xh;
        e2 += e * e;
    }
    *cost = isfinite(e2) ? e2 : INFINITY;
    mavid_svf_foh(n, c, xhat, f0, f1, f2);
    int cols[7], p = 0;
    for (int j = 0; j < (rest ? 4 : 6); ++j)
        cols[p++] = j;
    if (free_delay)
        cols[p++] = 6;
    for (int j = 0; j < p; ++j) {
        const double *src = X7 + (size_t)cols[j] * n;
        const double *zsrc = j == 0 ? f2 : j == 1 ? f1 : src;
        const double sign = j < 2 ? -1.0 : 1.0;
        double *xs = Xs + (size_t)j * n, *zs = Zs + (size_t)j * n;
        for (size_t k = 0; k < n; ++k) {
            xs[k] = src[k];
            zs[k] = sign * zsrc[k];
        }
    }
    if (mavid_solve_sums(n, p, Zs, 1, (ptrdiff_t)n, Xs, 1, (ptrdiff_t)n, target, th) != 0)
        return -1;
    for (size_t k = 0; k < n; ++k) {
        double acc = target[k];
        for (int j = 0; j < p; ++j)
            acc -= Xs[(size_t)j * n + k] * th[j];
        r[k] = acc;
    }
    return p;
}
