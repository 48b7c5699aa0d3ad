/* Bilinear value on the cell (i..i1) x (j..j1); exactly the node's value at a node. */
static gpcpid_real sched_lerp(const gpcpid_real tab[GPCPID_SCHED_NY][GPCPID_SCHED_NX], int i,
                              int i1, int j, int j1, gpcpid_real tx, gpcpid_real ty)
{
    const gpcpid_real a = (1 - tx) * tab[j][i] + tx * tab[j][i1];
    const gpcpid_real b = (1 - tx) * tab[j1][i] + tx * tab[j1][i1];
    return (1 - ty) * a + ty * b;
}
