/* A small FMI co-simulation host for the tests (tests/test_windows_binaries.py): compiled
 * with mingw-w64 for Windows (run under wine) and with gcc for Linux, for FMI 2.0 or, with
 * -DFMI_VERSION=3, FMI 3.0. It reads a script from stdin, one command a line, and writes
 * what it gets to stdout; doubles travel as the 16 hex digits of their IEEE 754 bits, so
 * nothing is lost in printing or parsing.
 *
 *   load K PATH TOKEN        load the binary PATH and instantiate it as component K
 *   enter K T0               (FMI 2.0: setup experiment and) enter initialisation at T0
 *   exit K                   exit initialisation
 *   r K VR HEX | i K VR N | b K VR N    set a Float64 (Real), Int32 (Integer), Boolean
 *   g K VR ...               print "g HEX ..." of Float64 (Real) values
 *   step K T H               one step of component K
 *   link KS VRS KD VRD       a connection (output VRS of KS to input VRD of KD), in order
 *   rec K VR                 a recorded Float64 (Real), in order
 *   xchg                     every link in order: get the source, set the destination
 *   loop N T0 H              Gauss-Seidel: for k = 0..N, xchg, print "row k HEX ...",
 *                            then (k < N) step every component in load order at T0 + k H
 *   free K                   terminate and free component K
 *
 * A log message is printed as "log STATUS MESSAGE", a call returning more than warning as
 * "status FUNCTION CODE"; a failed step ends the loop. */
#define __USE_MINGW_ANSI_STDIO 1
#include <inttypes.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#ifdef _WIN32
#include <windows.h>
#define LOAD(path) ((void *)LoadLibraryA(path))
#define SYM(lib, name) ((void *)GetProcAddress((HMODULE)(lib), name))
#else
#include <dlfcn.h>
#define LOAD(path) dlopen(path, RTLD_NOW | RTLD_LOCAL)
#define SYM(lib, name) dlsym(lib, name)
#endif

#ifndef FMI_VERSION
#define FMI_VERSION 2
#endif
#if FMI_VERSION == 3
#include "fmi3Functions.h"
typedef fmi3Instance Comp;
typedef fmi3ValueReference VR;
#else
#include "fmi2Functions.h"
typedef fmi2Component Comp;
typedef fmi2ValueReference VR;
#endif

#define MAX_COMPS 4
#define MAX_LINKS 64
#define MAX_VALUES 64

typedef struct {
    Comp c;
#if FMI_VERSION == 3
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3EnterInitializationModeTYPE *enter;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3SetFloat64TYPE *set_real;
    fmi3GetFloat64TYPE *get_real;
    fmi3SetInt32TYPE *set_int;
    fmi3SetBooleanTYPE *set_bool;
    fmi3DoStepTYPE *step;
    fmi3TerminateTYPE *terminate;
    fmi3FreeInstanceTYPE *free_instance;
#else
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2SetIntegerTYPE *set_int;
    fmi2SetBooleanTYPE *set_bool;
    fmi2DoStepTYPE *step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
#endif
} Fmu;

static Fmu comps[MAX_COMPS];
static int loaded[MAX_COMPS];
static int links[MAX_LINKS][4], n_links;
static int recs[MAX_VALUES][2], n_recs;

static double from_hex(const char *s)
{
    uint64_t bits = strtoull(s, NULL, 16);
    double v;
    memcpy(&v, &bits, sizeof v);
    return v;
}

static void put_hex(double v)
{
    uint64_t bits;
    memcpy(&bits, &v, sizeof bits);
    printf(" %016" PRIx64, bits);
}

static int checked(const char *fn, int status)
{
    if (status > 1) printf("status %s %d\n", fn, status);
    return status;
}

#if FMI_VERSION == 3
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message)
{
    (void)env; (void)category;
    printf("log %d %s\n", (int)status, message);
}
#else
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    char text[4096];
    va_list args;
    (void)env; (void)name; (void)category;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    printf("log %d %s\n", (int)status, text);
}
static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
#endif

static void *need(void *lib, const char *name)
{
    void *f = SYM(lib, name);
    if (!f) { printf("error: %s not exported\n", name); exit(2); }
    return f;
}

static int load(int k, const char *path, const char *token)
{
    void *lib = LOAD(path);
    Fmu *f = &comps[k];
    if (!lib) { printf("error: cannot load %s\n", path); return 2; }
#if FMI_VERSION == 3
    f->instantiate = (fmi3InstantiateCoSimulationTYPE *)need(lib, "fmi3InstantiateCoSimulation");
    f->enter = (fmi3EnterInitializationModeTYPE *)need(lib, "fmi3EnterInitializationMode");
    f->exit_init = (fmi3ExitInitializationModeTYPE *)need(lib, "fmi3ExitInitializationMode");
    f->set_real = (fmi3SetFloat64TYPE *)need(lib, "fmi3SetFloat64");
    f->get_real = (fmi3GetFloat64TYPE *)need(lib, "fmi3GetFloat64");
    f->set_int = (fmi3SetInt32TYPE *)need(lib, "fmi3SetInt32");
    f->set_bool = (fmi3SetBooleanTYPE *)need(lib, "fmi3SetBoolean");
    f->step = (fmi3DoStepTYPE *)need(lib, "fmi3DoStep");
    f->terminate = (fmi3TerminateTYPE *)need(lib, "fmi3Terminate");
    f->free_instance = (fmi3FreeInstanceTYPE *)need(lib, "fmi3FreeInstance");
    f->c = f->instantiate("host", token, NULL, fmi3False, fmi3True, fmi3False, fmi3False,
                          NULL, 0, NULL, logger, NULL);
#else
    f->instantiate = (fmi2InstantiateTYPE *)need(lib, "fmi2Instantiate");
    f->setup = (fmi2SetupExperimentTYPE *)need(lib, "fmi2SetupExperiment");
    f->enter = (fmi2EnterInitializationModeTYPE *)need(lib, "fmi2EnterInitializationMode");
    f->exit_init = (fmi2ExitInitializationModeTYPE *)need(lib, "fmi2ExitInitializationMode");
    f->set_real = (fmi2SetRealTYPE *)need(lib, "fmi2SetReal");
    f->get_real = (fmi2GetRealTYPE *)need(lib, "fmi2GetReal");
    f->set_int = (fmi2SetIntegerTYPE *)need(lib, "fmi2SetInteger");
    f->set_bool = (fmi2SetBooleanTYPE *)need(lib, "fmi2SetBoolean");
    f->step = (fmi2DoStepTYPE *)need(lib, "fmi2DoStep");
    f->terminate = (fmi2TerminateTYPE *)need(lib, "fmi2Terminate");
    f->free_instance = (fmi2FreeInstanceTYPE *)need(lib, "fmi2FreeInstance");
    f->c = f->instantiate("host", fmi2CoSimulation, token, "", &callbacks, fmi2False,
                          fmi2True);
#endif
    if (!f->c) { printf("error: cannot instantiate %s\n", path); return 2; }
    loaded[k] = 1;
    return 0;
}

static double get1(int k, VR vr)
{
    double v = 0.0;
#if FMI_VERSION == 3
    checked("GetFloat64", comps[k].get_real(comps[k].c, &vr, 1, &v, 1));
#else
    checked("GetReal", comps[k].get_real(comps[k].c, &vr, 1, &v));
#endif
    return v;
}

static void set1(int k, VR vr, double v)
{
#if FMI_VERSION == 3
    checked("SetFloat64", comps[k].set_real(comps[k].c, &vr, 1, &v, 1));
#else
    checked("SetReal", comps[k].set_real(comps[k].c, &vr, 1, &v));
#endif
}

static int do_step(int k, double t, double h)
{
#if FMI_VERSION == 3
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    fmi3Float64 last = t;
    return checked("DoStep", comps[k].step(comps[k].c, t, h, fmi3True, &event, &terminate,
                                           &early, &last));
#else
    return checked("DoStep", comps[k].step(comps[k].c, t, h, fmi2True));
#endif
}

static void exchange(void)
{
    for (int i = 0; i < n_links; i++)
        set1(links[i][2], (VR)links[i][3], get1(links[i][0], (VR)links[i][1]));
}

static int component(const char *s)
{
    int k = atoi(s);
    if (k < 0 || k >= MAX_COMPS) { printf("error: component %s out of range\n", s); exit(2); }
    return k;
}

int main(void)
{
    char line[4096];
    setvbuf(stdout, NULL, _IOFBF, 1 << 16);
    while (fgets(line, sizeof line, stdin)) {
        char *argv[MAX_VALUES + 4];
        int argc = 0;
        for (char *tok = strtok(line, " \t\r\n"); tok && argc < MAX_VALUES + 4;
             tok = strtok(NULL, " \t\r\n"))
            argv[argc++] = tok;
        if (argc == 0) continue;
        const char *cmd = argv[0];
        int takes = strcmp(cmd, "loop") && strcmp(cmd, "link") && strcmp(cmd, "xchg");
        int k = takes && argc > 1 ? component(argv[1]) : 0;
        if (takes && strcmp(cmd, "load") && !loaded[k]) {
            printf("error: component %d not loaded\n", k);
            return 2;
        }
        if (!strcmp(cmd, "load") && argc == 4) {
            if (load(k, argv[2], argv[3])) return 2;
        } else if (!strcmp(cmd, "enter") && argc == 3) {
            double t0 = from_hex(argv[2]);
#if FMI_VERSION == 3
            checked("EnterInitializationMode",
                    comps[k].enter(comps[k].c, fmi3False, 0.0, t0, fmi3False, 0.0));
#else
            checked("SetupExperiment", comps[k].setup(comps[k].c, fmi2False, 0.0, t0,
                                                      fmi2False, 0.0));
            checked("EnterInitializationMode", comps[k].enter(comps[k].c));
#endif
        } else if (!strcmp(cmd, "exit") && argc == 2) {
            checked("ExitInitializationMode", comps[k].exit_init(comps[k].c));
        } else if (!strcmp(cmd, "r") && argc == 4) {
            set1(k, (VR)strtoul(argv[2], NULL, 10), from_hex(argv[3]));
        } else if (!strcmp(cmd, "i") && argc == 4) {
            VR vr = (VR)strtoul(argv[2], NULL, 10);
#if FMI_VERSION == 3
            fmi3Int32 v = (fmi3Int32)atoi(argv[3]);
            checked("SetInt32", comps[k].set_int(comps[k].c, &vr, 1, &v, 1));
#else
            fmi2Integer v = (fmi2Integer)atoi(argv[3]);
            checked("SetInteger", comps[k].set_int(comps[k].c, &vr, 1, &v));
#endif
        } else if (!strcmp(cmd, "b") && argc == 4) {
            VR vr = (VR)strtoul(argv[2], NULL, 10);
#if FMI_VERSION == 3
            fmi3Boolean v = atoi(argv[3]) != 0;
            checked("SetBoolean", comps[k].set_bool(comps[k].c, &vr, 1, &v, 1));
#else
            fmi2Boolean v = atoi(argv[3]) != 0;
            checked("SetBoolean", comps[k].set_bool(comps[k].c, &vr, 1, &v));
#endif
        } else if (!strcmp(cmd, "g") && argc >= 3) {
            printf("g");
            for (int j = 2; j < argc; j++) put_hex(get1(k, (VR)strtoul(argv[j], NULL, 10)));
            printf("\n");
        } else if (!strcmp(cmd, "step") && argc == 4) {
            do_step(k, from_hex(argv[2]), from_hex(argv[3]));
        } else if (!strcmp(cmd, "link") && argc == 5 && n_links < MAX_LINKS) {
            for (int j = 0; j < 4; j++) links[n_links][j] = atoi(argv[1 + j]);
            n_links++;
        } else if (!strcmp(cmd, "rec") && argc == 3 && n_recs < MAX_VALUES) {
            recs[n_recs][0] = k;
            recs[n_recs][1] = atoi(argv[2]);
            n_recs++;
        } else if (!strcmp(cmd, "xchg") && argc == 1) {
            exchange();
        } else if (!strcmp(cmd, "loop") && argc == 4) {
            long n = atol(argv[1]);
            double t0 = from_hex(argv[2]), h = from_hex(argv[3]);
            for (long s = 0; s <= n; s++) {
                exchange();
                printf("row %ld", s);
                for (int j = 0; j < n_recs; j++) put_hex(get1(recs[j][0], (VR)recs[j][1]));
                printf("\n");
                if (s == n) break;
                int failed = 0;
                for (int c = 0; c < MAX_COMPS; c++)
                    if (loaded[c] && do_step(c, t0 + s * h, h) > 1) failed = 1;
                if (failed) break;
            }
        } else if (!strcmp(cmd, "free") && argc == 2) {
            comps[k].terminate(comps[k].c);
            comps[k].free_instance(comps[k].c);
            loaded[k] = 0;
        } else {
            printf("error: bad command %s (%d words)\n", cmd, argc);
            return 2;
        }
    }
    fflush(stdout);
    return 0;
}
