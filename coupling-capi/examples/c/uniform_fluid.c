/*
 * uniform_fluid: a fluid engine of the nZVI CFD-DEM co-simulation in plain C99, on the C
 * interface of the coupling protocol (coupling-capi/include/cfddem_coupling.h; described in
 * coupling-protocol/PROTOCOL.md, "The C interface").
 *
 * It takes the fluid role (the time master) of a coupled run: every coupling step it receives
 * the DEM's particle states and answers each particle with the scene's prescribed flow
 * (`fluid.flow`: uniform, at rest by default, or shear), free fluid (fraction 1), no pressure
 * gradient, and the drag of the scene's `coupling.drag_law`, built by the library as every
 * fluid engine of the project builds it (PROTOCOL.md section 11). It writes
 * fluid_timeseries.csv (the momentum the particles took from the fluid, per step) to --out.
 *
 * Flags, as every engine takes them (PROTOCOL.md section 1.3): --case CASE.toml, --run-id ID,
 * --out DIR, --record FILE, --end-time S; --replay, --replay-tolerance and --resume are
 * refused, as is any other flag (exit status 2).
 *
 * Build (see docs/ENGINES.md):
 *   cargo build --release -p coupling-capi
 *   cc -std=c99 -Wall -Wextra -pedantic -O2 -Icoupling-capi/include \
 *      coupling-capi/examples/c/uniform_fluid.c -Ltarget/release -lcfddem_coupling \
 *      -Wl,-rpath,$PWD/target/release -lm -o uniform-fluid
 */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "cfddem_coupling.h"

#define ENGINE_NAME "uniform-fluid-c"
#define ENGINE_VERSION "0.1.0"

/* Exit status of a command-line or scene error, as the Rust engines and the runner use it. */
#define EXIT_BAD_INPUT 2

/* The records must have the byte layouts of PROTOCOL.md section 3 (checked at compile time:
 * a negative array size does not compile). */
typedef char particle_state_is_88_bytes[sizeof(CfddemParticleState) == 88 ? 1 : -1];
typedef char fluid_sample_is_96_bytes[sizeof(CfddemFluidSample) == 96 ? 1 : -1];

static const char USAGE[] =
    "usage: " ENGINE_NAME " --case CASE.toml --run-id ID [--out DIR] [--record FILE] [--end-time S]\n";

struct args {
    const char *case_path;
    const char *run_id;
    const char *out;
    const char *record;
    double end_time_s; /* NaN: the scene's run.end_time_s */
};

static void say(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, ENGINE_NAME ": ");
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\n");
    va_end(ap);
}

/* A command-line error: one line naming it, the usage, exit status 2. */
static int usage_error(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, ENGINE_NAME ": error: ");
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\n%s", USAGE);
    va_end(ap);
    return EXIT_BAD_INPUT;
}

/* Parses argv into `a`; returns 0, or the exit status of a command-line error. */
static int parse_args(int argc, char **argv, struct args *a)
{
    int i;
    a->case_path = NULL;
    a->run_id = NULL;
    a->out = "out";
    a->record = NULL;
    a->end_time_s = NAN;
    for (i = 1; i < argc; i++) {
        const char *flag = argv[i];
        const char *value = i + 1 < argc ? argv[i + 1] : NULL;
        if (strcmp(flag, "--help") == 0 || strcmp(flag, "-h") == 0) {
            fputs(USAGE, stdout);
            exit(0);
        }
        if (strcmp(flag, "--version") == 0) {
            printf("%s %s\n", ENGINE_NAME, ENGINE_VERSION);
            exit(0);
        }
        if (strcmp(flag, "--replay") == 0 || strcmp(flag, "--replay-tolerance") == 0 ||
            strcmp(flag, "--resume") == 0) {
            return usage_error("%s is not supported by this engine: it runs against a live DEM "
                               "from step 0 only (replay a recording with target/release/"
                               "fluid-solver --replay FILE)",
                               flag);
        }
        if (strcmp(flag, "--case") != 0 && strcmp(flag, "--run-id") != 0 &&
            strcmp(flag, "--out") != 0 && strcmp(flag, "--record") != 0 &&
            strcmp(flag, "--end-time") != 0) {
            return usage_error("unknown flag '%s'", flag);
        }
        if (value == NULL) {
            return usage_error("%s needs a value", flag);
        }
        i++;
        if (strcmp(flag, "--case") == 0) {
            a->case_path = value;
        } else if (strcmp(flag, "--run-id") == 0) {
            a->run_id = value;
        } else if (strcmp(flag, "--out") == 0) {
            a->out = value;
        } else if (strcmp(flag, "--record") == 0) {
            a->record = value;
        } else {
            char *end = NULL;
            errno = 0;
            a->end_time_s = strtod(value, &end);
            if (errno != 0 || end == value || *end != '\0' || !isfinite(a->end_time_s)) {
                return usage_error("--end-time '%s' is not a number of seconds", value);
            }
        }
    }
    if (a->case_path == NULL) {
        return usage_error("the following argument is required: --case");
    }
    if (a->run_id == NULL) {
        return usage_error("the following argument is required: --run-id");
    }
    return 0;
}

/* Creates `dir` and its parents (mkdir -p); returns 0 or -1 with errno set. */
static int make_dirs(const char *dir)
{
    char path[4096];
    size_t i, n = strlen(dir);
    if (n == 0 || n >= sizeof path) {
        errno = ENAMETOOLONG;
        return -1;
    }
    memcpy(path, dir, n + 1);
    for (i = 1; i <= n; i++) {
        if (path[i] == '/' || path[i] == '\0') {
            char c = path[i];
            path[i] = '\0';
            if (mkdir(path, 0777) != 0 && errno != EEXIST) {
                return -1;
            }
            path[i] = c;
        }
    }
    return 0;
}

/* The library's last error, copied (a later call may replace it). */
static void last_error(char *buf, size_t len)
{
    snprintf(buf, len, "%s", cfddem_last_error_message());
}

/* Ends a failed run: tells the peer why (Abort), frees the endpoint, prints the error line
 * the runner shows, and returns exit status 1. */
static int fail_run(CfddemEndpoint *ep, const char *message)
{
    char reason[1024];
    snprintf(reason, sizeof reason, ENGINE_NAME ": %s", message);
    cfddem_abort(ep, reason);
    cfddem_close(ep);
    say("error: %s", message);
    return 1;
}

int main(int argc, char **argv)
{
    struct args a;
    CfddemEndpoint *ep = NULL;
    CfddemCaseInfo info;
    CfddemParticleState *particles = NULL;
    CfddemFluidSample *samples = NULL;
    FILE *csv = NULL;
    char csv_path[4096];
    char message[8192];
    uint64_t n;
    size_t count = 0, i;
    int rc;
    uint32_t version = cfddem_capi_version();

    if ((rc = parse_args(argc, argv, &a)) != 0) {
        return rc;
    }
    /* A library of another major version, or an older minor one, is not what this program
     * was built against. */
    if (version >> 16 != CFDDEM_CAPI_VERSION_MAJOR ||
        version < ((uint32_t)CFDDEM_CAPI_VERSION_MAJOR << 16 | CFDDEM_CAPI_VERSION_MINOR)) {
        say("error: libcfddem_coupling has C interface version %u.%u, this engine was built "
            "against %u.%u",
            (unsigned)(version >> 16), (unsigned)(version & 0xffff),
            (unsigned)CFDDEM_CAPI_VERSION_MAJOR, (unsigned)CFDDEM_CAPI_VERSION_MINOR);
        return 1;
    }

    rc = cfddem_open(CFDDEM_ROLE_FLUID, a.case_path, a.run_id, a.end_time_s, a.record,
                     ENGINE_NAME, ENGINE_VERSION, &ep);
    if (rc != CFDDEM_OK) {
        say("error: %s", cfddem_last_error_message());
        return rc == CFDDEM_ERR_SCENE || rc == CFDDEM_ERR_BAD_ARGUMENT ? EXIT_BAD_INPUT : 1;
    }
    if (cfddem_case_info(ep, &info) != CFDDEM_OK) {
        last_error(message, sizeof message);
        return fail_run(ep, message);
    }
    if (info.fluid_solver != CFDDEM_FLUID_PRESCRIBED_FLOW) {
        cfddem_abort(ep, ENGINE_NAME ": the scene's fluid.solver is not prescribed-flow");
        cfddem_close(ep);
        say("error: %s: `fluid.solver` = \"finite-volume\": this engine answers with the "
            "prescribed flow fluid.flow only (run the scene with fluid-solver)",
            a.case_path);
        return EXIT_BAD_INPUT;
    }

    particles = calloc((size_t)info.particle_capacity, sizeof *particles);
    samples = calloc((size_t)info.particle_capacity, sizeof *samples);
    snprintf(csv_path, sizeof csv_path, "%s/fluid_timeseries.csv", a.out);
    if (particles == NULL || samples == NULL) {
        return fail_run(ep, "out of memory for the particle buffers");
    }
    if (make_dirs(a.out) != 0 || (csv = fopen(csv_path, "w")) == NULL) {
        snprintf(message, sizeof message, "%s: cannot write output: %s", a.out, strerror(errno));
        return fail_run(ep, message);
    }
    fputs("time_s,particles,momentum_to_particles_x_n_s,momentum_to_particles_y_n_s,"
          "momentum_to_particles_z_n_s\n",
          csv);

    if (cfddem_connect(ep) != CFDDEM_OK) {
        /* A refused handshake has told the peer already; nothing else to tell before it. */
        say("error: %s", cfddem_last_error_message());
        cfddem_close(ep);
        return 1;
    }
    say("fluid run starts: %llu steps of %g s, prescribed flow",
        (unsigned long long)info.coupling_steps, info.dt_fluid_s);

    /* PROTOCOL.md section 6.2: receive Particles(n), answer Fluid(n + 1), advance; the last
     * Particles(N) is not answered, the run ends with Stop. */
    for (n = 0;; n++) {
        double j[3] = {0.0, 0.0, 0.0};
        if (cfddem_fluid_receive(ep, particles, (size_t)info.particle_capacity, &count) != CFDDEM_OK) {
            last_error(message, sizeof message);
            return fail_run(ep, message);
        }
        /* The momentum the particles took from the fluid over the interval that just ended:
         * reported, not removed (a prescribed flow is one-way coupled). */
        for (i = 0; i < count; i++) {
            j[0] += particles[i].momentum_from_fluid_n_s[0];
            j[1] += particles[i].momentum_from_fluid_n_s[1];
            j[2] += particles[i].momentum_from_fluid_n_s[2];
        }
        fprintf(csv, "%.17g,%lu,%.17g,%.17g,%.17g\n", (double)n * info.dt_fluid_s,
                (unsigned long)count, j[0], j[1], j[2]);
        if (n == info.coupling_steps) {
            break;
        }
        for (i = 0; i < count; i++) {
            static const double no_gradient[3] = {0.0, 0.0, 0.0};
            double u[3];
            if (cfddem_prescribed_flow_velocity(ep, particles[i].position_m, u) != CFDDEM_OK ||
                cfddem_fluid_sample(ep, &particles[i], u, 1.0, no_gradient, &samples[i]) != CFDDEM_OK) {
                last_error(message, sizeof message);
                return fail_run(ep, message);
            }
        }
        if (cfddem_fluid_send(ep, samples, count) != CFDDEM_OK || cfddem_advance(ep) != CFDDEM_OK) {
            last_error(message, sizeof message);
            return fail_run(ep, message);
        }
    }
    if (fclose(csv) != 0) {
        snprintf(message, sizeof message, "%s: cannot write output: %s", csv_path, strerror(errno));
        return fail_run(ep, message);
    }
    if (cfddem_finalize(ep) != CFDDEM_OK) {
        say("error: %s", cfddem_last_error_message());
        cfddem_close(ep);
        return 1;
    }
    cfddem_close(ep);
    free(particles);
    free(samples);
    say("fluid run finished");
    return 0;
}
