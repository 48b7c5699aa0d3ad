/* Clamped interpolation cell of v on the increasing axis g[0..n-1] (n >= 2): returns i with
 * g[i] <= v < g[i+1] and *t = (v - g[i]) / (g[i+1] - g[i]); below the axis i = 0, t = 0; at
 * or above its end i = n - 2, t = 1 (no extrapolation). */
static int sched_cell(const gpcpid_real *g, int n, gpcpid_real v, gpcpid_real *t)
{
    int i = 0;
    if (v <= g[0]) {
        *t = (gpcpid_real)0;
        return 0;
    }
    if (v >= g[n - 1]) {
        *t = (gpcpid_real)1;
        return n - 2;
    }
    while (v >= g[i + 1]) {
        ++i;
    }
    *t = (v - g[i]) / (g[i + 1] - g[i]);
    return i;
}
