/* gpcpid_replay.c: replay harness of the generated autopilot (not flight code).
 *
 *   replay IN.csv OUT.csv [Y0]
 *   replay --selftest       (gpcpid_selftest: exit 0 if it passes)
 *
 * IN.csv: a trace.csv of gpcpid simulate; columns are found by their header names: t,
 * reference, roll_measured (and, for a schedule, the scheduling variables). One autopilot
 * step per row, in order. The autopilot starts from the sensor reading Y0 (the controllers'
 * "previous sample", the reference model's start); by default the noise-free roll of the
 * first row (column roll, which equals the simulator's noise-free initial sensor reading for
 * a run that starts at rest), or the first roll_measured if there is no roll column.
 * For a schedule, the optional columns of a gpcpid fly trace: reference_seen (what the PIDs
 * see, instead of reference) and ff_fin, ff_thruster (feedforward commands: gpcpid_step_ff
 * when either is present, a missing one 0).
 * OUT.csv: t,u_fin,u_thruster (17 significant digits), one row per input row.
 * Errors: one line on stderr, exit code 2.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "gpcpid_autopilot.h"

#define REPLAY_LINE 65536
#define REPLAY_MAX_COLS 512
#ifdef GPCPID_SINGLE
#define REPLAY_SELFTEST_TOL 1e-3
#else
#define REPLAY_SELFTEST_TOL 1e-12
#endif

static char line[REPLAY_LINE];
static char *fields[REPLAY_MAX_COLS];

static int fail(const char *msg, const char *arg)
{
    fprintf(stderr, "replay: error: %s%s\n", msg, arg ? arg : "");
    return 2;
}

/* read one line into `line` without its end of line; 1 ok, 0 end of file, -1 too long */
static int read_line(FILE *f)
{
    size_t n;
    if (!fgets(line, sizeof line, f)) {
        return 0;
    }
    n = strlen(line);
    if (n == sizeof line - 1 && line[n - 1] != '\n' && !feof(f)) {
        return -1;
    }
    while (n > 0 && (line[n - 1] == '\n' || line[n - 1] == '\r')) {
        line[--n] = '\0';
    }
    return 1;
}

static int split(char *s)
{
    int n = 1;
    fields[0] = s;
    for (; *s; ++s) {
        if (*s == ',') {
            if (n == REPLAY_MAX_COLS) {
                return -1;
            }
            *s = '\0';
            fields[n++] = s + 1;
        }
    }
    return n;
}

static int find_col(char **f, int n, const char *name)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (strcmp(f[i], name) == 0) {
            return i;
        }
    }
    return -1;
}

/* a CSV number; an empty field is NaN (how pandas writes a missing value) */
static double num(const char *s, int *ok)
{
    char *end;
    double v;
    if (*s == '\0') {
        return NAN;
    }
    v = strtod(s, &end);
    if (end == s || *end != '\0') {
        *ok = 0;
    }
    return v;
}

int main(int argc, char **argv)
{
    FILE *in;
    FILE *out;
    int nf;
    int c_t;
    int c_r;
    int c_y;
    int c_roll;
${column_declarations}
    int rc;
    int ok = 1;
    int have_y0 = 0;
    long row = 0;
    double y0 = 0.0;
    double t;
    double r;
    double y;
${value_declarations}
${setpoint_declarations}
    char where[64];
    gpcpid_state st;
    gpcpid_commands u;

    if (argc == 2 && strcmp(argv[1], "--selftest") == 0) {
        const double dev = gpcpid_selftest();
        printf("selftest: largest deviation %.3g of the command range\n", dev);
        return dev <= REPLAY_SELFTEST_TOL ? 0 : 1;
    }
    if (argc != 3 && argc != 4) {
        return fail("usage: replay IN.csv OUT.csv [Y0] | replay --selftest", NULL);
    }
    if (argc == 4) {
        y0 = num(argv[3], &ok);
        if (!ok || !(y0 == y0)) {
            return fail("Y0 must be a number, got ", argv[3]);
        }
        have_y0 = 1;
    }
    in = fopen(argv[1], "r");
    if (!in) {
        return fail("cannot open ", argv[1]);
    }
    rc = read_line(in);
    if (rc <= 0) {
        fclose(in);
        return fail(rc < 0 ? "header line too long in " : "empty input ", argv[1]);
    }
    nf = split(line);
    if (nf < 0) {
        fclose(in);
        return fail("too many columns in ", argv[1]);
    }
    c_t = find_col(fields, nf, "t");
    c_r = find_col(fields, nf, "reference");
    c_y = find_col(fields, nf, "roll_measured");
    c_roll = find_col(fields, nf, "roll");
    if (c_t < 0 || c_r < 0 || c_y < 0) {
        fclose(in);
        return fail("input needs the columns t, reference, roll_measured: ", argv[1]);
    }
${column_lookups}
${setpoint_lookups}
    out = fopen(argv[2], "w");
    if (!out) {
        fclose(in);
        return fail("cannot write ", argv[2]);
    }
    fprintf(out, "t,u_fin,u_thruster\n");
    while ((rc = read_line(in)) != 0) {
        if (rc < 0 || split(line) != nf) {
            sprintf(where, "%ld", row + 2);
            fclose(in);
            fclose(out);
            return fail(rc < 0 ? "line too long: line " : "wrong number of fields: line ",
                        where);
        }
        t = num(fields[c_t], &ok);
        r = num(fields[c_r], &ok);
        y = num(fields[c_y], &ok);
${value_reads}
${setpoint_reads}
        if (!ok) {
            sprintf(where, "%ld", row + 2);
            fclose(in);
            fclose(out);
            return fail("not a number: line ", where);
        }
        if (row == 0) {
            if (!have_y0) {
                y0 = c_roll >= 0 ? num(fields[c_roll], &ok) : y;
            }
            gpcpid_init(&st, (gpcpid_real)r, (gpcpid_real)y0);
        }
        u = ${step_call};
        fprintf(out, "%.17g,%.17g,%.17g\n", t, (double)u.fin, (double)u.thruster);
        ++row;
    }
    fclose(in);
    if (fclose(out) != 0) {
        return fail("cannot write ", argv[2]);
    }
    return 0;
}
