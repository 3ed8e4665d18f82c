/* The cost of the FMI frame for a robot allocator, as bench_frame.c measures it for the planar
 * one: in one process, one sample through a packaged robot allocator FMU of the generic library
 * (make fmus ships PandaAllocator; three fmi2SetReal: y_ref[1..m], q[1..n], qd[1..n]; one
 * fmi2DoStep; one fmi2GetReal of tau[1..n], dq[1..n]) against the same sample through the native
 * robot C API (eka_robot_allocator_step with eka_robot_config_default's defaults, the FMU's by
 * design), in batches alternated between the two, so that the machine's drifts of speed fall on
 * both alike.
 *
 *   bench_frame_robot <unpacked FMU dir> <vr of q[1]> <vr of qd[1]> <vr of dq[1]>
 *                     <Allocator.so> <GUID> <vr of y_ref[1]> <vr of tau[1]> [step size, 1e-3]
 *                     [steps per batch, 2000] [batches per side, 15]
 *
 * (make bench-step passes the value references, the GUID and the step size of the FMU's
 * modelDescription.xml.) The FMU reads its robot from <dir>/resources at fmi2Instantiate (given
 * as a file URI, as an importer passes it); the native side reads the same robot.urdf, with the
 * tip and the task of the same robot.txt (one with its own `ts` is refused: its defaults are not
 * eka_robot_config_default's). The joints hold a fixed configuration away from any singularity,
 * the target is the tip's pose there moved a few cm, and both get the same inputs at every
 * sample, so they compute the same numbers: after every batch the outputs of the two must be
 * equal bit for bit, else the program stops with status 1 (it would be timing two different
 * computations). Prints each side's median thread CPU time per sample over its batches, in ns,
 * and their ratio, as "frame_ratio <FMU / native>". Never a test: it measures, it asserts
 * nothing about speed. */
#define _POSIX_C_SOURCE 200809L
#define _XOPEN_SOURCE 700 /* realpath */
#include "bench_fmu.h"
#include "bench_alternate.h"
#include "ekf_allocator.h"
#include "file_uri.h"

#define MAXN 16
#define ROBOT_ARGS 4 /* the arguments before bench_frame.c's */

/* The value of `key` in robot.txt's text (`key = value` lines, '#' comments), into out; 0 if
 * there is no such line. */
static int robot_txt(const char *text, const char *key, char *out, size_t cap) {
    const size_t k = strlen(key);
    for (const char *line = text, *next; *line; line = next) {
        next = line + strcspn(line, "\n");
        next += *next == '\n';
        const char *v = line + k;
        if (strncmp(line, key, k) != 0 || (*v != ' ' && *v != '=')) continue;
        v += strspn(v, " ");
        if (*v++ != '=') continue;
        v += strspn(v, " ");
        size_t len = strcspn(v, " \r\n");
        if (len >= cap) return 0;
        memcpy(out, v, len);
        out[len] = '\0';
        return 1;
    }
    return 0;
}

/* The robot of the FMU in `dir`: its resources' robot.urdf, tip and task. Exits with status 2
 * if robot.txt cannot be read, or names a `ts` or a task this program does not know. */
static EkaRobot *fmu_robot(const char *dir) {
    char path[4096], text[4097], tip[256], task[32];
    snprintf(path, sizeof path, "%s/resources/robot.txt", dir);
    FILE *f = fopen(path, "rb");
    size_t len = f ? fread(text, 1, sizeof text - 1, f) : 0;
    if (f) fclose(f);
    text[len] = '\0';
    if (!robot_txt(text, "tip", tip, sizeof tip) || !robot_txt(text, "task", task, sizeof task) ||
        robot_txt(text, "ts", path, sizeof path)) {
        fprintf(stderr, "%s/resources/robot.txt: no tip and task, or a ts\n", dir);
        exit(2);
    }
    EkaTask t = !strcmp(task, "pose")       ? EKA_TASK_POSE
                : !strcmp(task, "position") ? EKA_TASK_POSITION
                : !strcmp(task, "planar")   ? EKA_TASK_PLANAR
                                            : (EkaTask)-1;
    if (t < 0) {
        fprintf(stderr, "task = %s: not pose, position or planar\n", task);
        exit(2);
    }
    snprintf(path, sizeof path, "%s/resources/robot.urdf", dir);
    EkaRobot *r = NULL;
    CHECK(eka_robot_from_urdf_file(path, tip, t, &r));
    return r;
}

/* Both sides: the FMU's instance, value references and outputs, the native allocator and its
 * outputs, the inputs they share. */
struct sides {
    fmi2Component c;
    double h, t;
    size_t n, m;
    fmi2ValueReference vr_y[7], vr_q[MAXN], vr_qd[MAXN], out_vr[2 * MAXN];
    fmi2Real out[2 * MAXN];
    EkaRobotAllocator *a;
    double tau[MAXN], dq[MAXN];
    fmi2Real y_ref[7], q[MAXN], qd[MAXN];
};

static void fmu_batch(void *ctx, long steps) {
    struct sides *s = ctx;
    for (long k = 0; k < steps; k++) {
        CHECK(F.SetReal(s->c, s->vr_y, s->m, s->y_ref));
        CHECK(F.SetReal(s->c, s->vr_q, s->n, s->q));
        CHECK(F.SetReal(s->c, s->vr_qd, s->n, s->qd));
        CHECK(F.DoStep(s->c, s->t, s->h, fmi2True));
        CHECK(F.GetReal(s->c, s->out_vr, 2 * s->n, s->out));
        s->t += s->h;
    }
}

static void native_batch(void *ctx, long steps) {
    struct sides *s = ctx;
    for (long k = 0; k < steps; k++)
        CHECK(eka_robot_allocator_step(s->a, s->q, s->qd, s->n, s->y_ref, s->m, s->tau, s->dq));
}

static int same(const void *ctx) {
    const struct sides *s = ctx;
    size_t bytes = s->n * sizeof s->tau[0];
    return !memcmp(s->out, s->tau, bytes) && !memcmp(s->out + s->n, s->dq, bytes);
}

int main(int argc, char **argv) {
    struct bench_args args;
    parse_args(argc, argv, ROBOT_ARGS,
               "<unpacked FMU dir> <vr of q[1]> <vr of qd[1]> <vr of dq[1]> <Allocator.so> <GUID> "
               "<vr of y_ref[1]> <vr of tau[1]> [step size] [steps per batch] [batches]",
               2000, 15, BENCH_MAX_BATCHES, &args);
    const char *dir = argv[1];
    const fmi2ValueReference q0 = (fmi2ValueReference)strtoul(argv[2], NULL, 10),
                             qd0 = (fmi2ValueReference)strtoul(argv[3], NULL, 10),
                             dq0 = (fmi2ValueReference)strtoul(argv[4], NULL, 10);
    char resources[8192];
    if (!file_uri(dir, resources, sizeof resources)) {
        fprintf(stderr, "%s: no file URI of its resources\n", dir);
        return 2;
    }
    struct sides s = {0};
    s.c = open_instance(args.path, args.guid, resources);
    s.h = args.h;

    EkaRobot *r = fmu_robot(dir);
    const size_t n = s.n = eka_robot_n_joints(r), m = s.m = eka_robot_task_dim(r);
    if (n < 1 || n > MAXN) return 2;
    EkaRobotConfig cfg;
    CHECK(eka_robot_config_default(r, &cfg, sizeof cfg));
    CHECK(eka_robot_allocator_new(r, &cfg, &s.a));

    /* The joints hold a configuration away from any singularity and from the limits (for the
     * Panda, its "ready" pose: elbow bent, wrist up); a joint's limits, when it has finite ones,
     * clamp it to 0.1 of its range inside them. The target is the tip's pose there, its position
     * moved (3, 2, -2) cm: a real allocation step at every sample. */
    const double ready[7] = {0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785};
    double lo[MAXN], hi[MAXN];
    CHECK(eka_robot_limits(r, n, lo, hi, NULL));
    for (size_t i = 0; i < n; i++) {
        double margin = 0.1 * (hi[i] - lo[i]), v = i < 7 ? ready[i] : 0.0;
        s.q[i] = v < lo[i] + margin ? lo[i] + margin : v > hi[i] - margin ? hi[i] - margin : v;
    }
    CHECK(eka_robot_pose(r, s.q, n, s.y_ref, m));
    const double move[3] = {0.03, 0.02, -0.02};
    for (size_t i = 0; i < m && i < 3; i++) s.y_ref[i] += move[i];

    for (size_t i = 0; i < m; i++) s.vr_y[i] = args.in0 + (fmi2ValueReference)i;
    for (size_t i = 0; i < n; i++) {
        s.vr_q[i] = q0 + (fmi2ValueReference)i;
        s.vr_qd[i] = qd0 + (fmi2ValueReference)i;
        s.out_vr[i] = args.out0 + (fmi2ValueReference)i;
        s.out_vr[n + i] = dq0 + (fmi2ValueReference)i;
    }
    char fmu[128];
    snprintf(fmu, sizeof fmu, "robot allocator FMU, n = %zu, m = %zu (3 fmi2SetReal, fmi2DoStep, "
                              "fmi2GetReal)", n, m);
    bench_alternate("bench_frame_robot", &s, fmu_batch, native_batch, same, args.steps, args.reps,
                    fmu, "native eka_robot_allocator_step");
    CHECK(F.Terminate(s.c));
    F.FreeInstance(s.c);
    eka_robot_allocator_free(s.a);
    eka_robot_free(r);
    return 0;
}
