/* A minimal FMI 2.0 co-simulation host in C for the tests (tests/test_fmu_c_host.py).
 *
 * Usage: fmi_host <unzipped FMU folder> <modelIdentifier> <GUID>   (commands on stdin)
 * It dlopens binaries/linux64/<modelIdentifier>.so (no LD_PRELOAD, no PYTHONPATH needed) and runs
 * one command per line against up to 8 instances, printing "= <command> <status> [values]" per
 * command and "LOG <instance> <status> <category> <message>" per logged message:
 *   inst K NAME LOGGING      fmi2Instantiate (co-simulation) into slot K
 *   use K                    later commands act on instance K
 *   setup T0 | enter | exit | terminate | reset | free
 *   setr VR X | seti VR N | getr VR... | geti VR... | step T H
 *   gets S | sets S | frees S | ser S | deser S (last serialized bytes) | deserhex S HEX
 *   sets_foreign             fmi2SetFMUstate with a pointer the FMU never gave out
 *   status                   fmi2GetBooleanStatus(fmi2Terminated)
 *   cycles N NAME            N x (fmi2Instantiate, fmi2FreeInstance); prints the resident memory
 *                            growth in kB over the last N/2 cycles (after warming up)
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void* fmi2Component;
typedef void* fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status;
typedef struct {
    void (*logger)(void*, const char*, int, const char*, const char*, ...);
    void* (*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void*);
    void (*stepFinished)(void*, int);
    void* componentEnvironment;
} callbacks;

static void logger(void* env, const char* name, int status, const char* category, const char* message, ...) {
    char text[8192];
    va_list ap;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap); /* the message is a format string (FMI 2.0) */
    va_end(ap);
    for (char* p = text; *p; p++)
        if (*p == '\n') *p = ' ';
    printf("LOG %s %d %s %s\n", name ? name : "?", status, category ? category : "-", text);
    (void)env;
}

static void* lib;
static void* sym(const char* name) {
    void* f = dlsym(lib, name);
    if (!f) {
        printf("missing %s\n", name);
        exit(2);
    }
    return f;
}
#define F(T, name) ((T)sym(name))
typedef fmi2Status (*f_c)(fmi2Component);

static long rss_kb(void) {
    long pages = 0, resident = 0;
    FILE* f = fopen("/proc/self/statm", "r");
    if (f) {
        if (fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = 0;
        fclose(f);
    }
    return resident * 4;
}

int main(int argc, char** argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: fmi_host <folder> <modelIdentifier> <GUID>\n");
        return 2;
    }
    char path[4096], uri[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        printf("dlopen failed: %s\n", dlerror());
        return 3;
    }
    snprintf(uri, sizeof uri, "file://%s/resources", argv[1]);
    callbacks cb = {logger, calloc, free, NULL, NULL};
    fmi2Component inst[8] = {0};
    fmi2FMUstate states[16] = {0};
    char* bytes = NULL;
    size_t nbytes = 0;
    int k = 0;
    char line[8192];
    while (fgets(line, sizeof line, stdin)) {
        char cmd[64] = "";
        int off = 0;
        if (sscanf(line, "%63s %n", cmd, &off) < 1 || cmd[0] == '#') continue;
        char* rest = line + off;
        fmi2Component c = inst[k];
        fmi2Status st = -1;
        char out[4096] = "";
        if (!strcmp(cmd, "inst")) {
            int slot, logging;
            char name[256];
            sscanf(rest, "%d %255s %d", &slot, name, &logging);
            inst[slot] = F(fmi2Component(*)(const char*, int, const char*, const char*, const callbacks*, int, int),
                           "fmi2Instantiate")(name, 1, argv[3], uri, &cb, 0, logging);
            k = slot;
            st = inst[slot] ? 0 : 3;
        } else if (!strcmp(cmd, "use")) {
            sscanf(rest, "%d", &k);
            st = 0;
        } else if (!strcmp(cmd, "setup")) {
            double t0 = 0;
            sscanf(rest, "%lf", &t0);
            st = F(fmi2Status(*)(fmi2Component, int, double, double, int, double), "fmi2SetupExperiment")(
                c, 0, 0.0, t0, 0, 0.0);
        } else if (!strcmp(cmd, "enter")) {
            st = F(f_c, "fmi2EnterInitializationMode")(c);
        } else if (!strcmp(cmd, "exit")) {
            st = F(f_c, "fmi2ExitInitializationMode")(c);
        } else if (!strcmp(cmd, "terminate")) {
            st = F(f_c, "fmi2Terminate")(c);
        } else if (!strcmp(cmd, "reset")) {
            st = F(f_c, "fmi2Reset")(c);
        } else if (!strcmp(cmd, "free")) {
            F(void (*)(fmi2Component), "fmi2FreeInstance")(c);
            inst[k] = NULL;
            st = 0;
        } else if (!strcmp(cmd, "setr")) {
            fmi2ValueReference vr;
            double x;
            sscanf(rest, "%u %lf", &vr, &x);
            st = F(fmi2Status(*)(fmi2Component, const fmi2ValueReference*, size_t, const double*), "fmi2SetReal")(
                c, &vr, 1, &x);
        } else if (!strcmp(cmd, "seti")) {
            fmi2ValueReference vr;
            int x;
            sscanf(rest, "%u %d", &vr, &x);
            st = F(fmi2Status(*)(fmi2Component, const fmi2ValueReference*, size_t, const int*), "fmi2SetInteger")(
                c, &vr, 1, &x);
        } else if (!strcmp(cmd, "getr") || !strcmp(cmd, "geti")) {
            fmi2ValueReference vr[64];
            size_t n = 0;
            int used;
            while (n < 64 && sscanf(rest, "%u%n", &vr[n], &used) == 1) {
                rest += used;
                n++;
            }
            if (cmd[3] == 'r') {
                double v[64];
                st = F(fmi2Status(*)(fmi2Component, const fmi2ValueReference*, size_t, double*), "fmi2GetReal")(
                    c, vr, n, v);
                for (size_t i = 0; i < n && st <= 1; i++)
                    snprintf(out + strlen(out), sizeof out - strlen(out), " %.17g", v[i]);
            } else {
                int v[64];
                st = F(fmi2Status(*)(fmi2Component, const fmi2ValueReference*, size_t, int*), "fmi2GetInteger")(
                    c, vr, n, v);
                for (size_t i = 0; i < n && st <= 1; i++)
                    snprintf(out + strlen(out), sizeof out - strlen(out), " %d", v[i]);
            }
        } else if (!strcmp(cmd, "step")) {
            double t, h;
            sscanf(rest, "%lf %lf", &t, &h);
            st = F(fmi2Status(*)(fmi2Component, double, double, int), "fmi2DoStep")(c, t, h, 0);
        } else if (!strcmp(cmd, "gets")) {
            int s;
            sscanf(rest, "%d", &s);
            st = F(fmi2Status(*)(fmi2Component, fmi2FMUstate*), "fmi2GetFMUstate")(c, &states[s]);
        } else if (!strcmp(cmd, "sets")) {
            int s;
            sscanf(rest, "%d", &s);
            st = F(fmi2Status(*)(fmi2Component, fmi2FMUstate), "fmi2SetFMUstate")(c, states[s]);
        } else if (!strcmp(cmd, "sets_foreign")) {
            static char foreign[256];
            st = F(fmi2Status(*)(fmi2Component, fmi2FMUstate), "fmi2SetFMUstate")(c, foreign);
        } else if (!strcmp(cmd, "frees")) {
            int s;
            sscanf(rest, "%d", &s);
            fmi2FMUstate keep = states[s];
            st = F(fmi2Status(*)(fmi2Component, fmi2FMUstate*), "fmi2FreeFMUstate")(c, &states[s]);
            states[s] = keep; /* keep the dangling pointer: later commands may misuse it */
        } else if (!strcmp(cmd, "ser")) {
            int s;
            sscanf(rest, "%d", &s);
            st = F(fmi2Status(*)(fmi2Component, fmi2FMUstate, size_t*), "fmi2SerializedFMUstateSize")(
                c, states[s], &nbytes);
            if (st <= 1) {
                free(bytes);
                bytes = malloc(nbytes ? nbytes : 1);
                st = F(fmi2Status(*)(fmi2Component, fmi2FMUstate, char*, size_t), "fmi2SerializeFMUstate")(
                    c, states[s], bytes, nbytes);
                snprintf(out, sizeof out, " %zu", nbytes);
            }
        } else if (!strcmp(cmd, "deser") || !strcmp(cmd, "deserhex")) {
            int s, used = 0;
            sscanf(rest, "%d %n", &s, &used);
            if (cmd[5] == 'h') {
                rest += used;
                free(bytes);
                nbytes = strspn(rest, "0123456789abcdef") / 2;
                bytes = malloc(nbytes + 1);
                for (size_t i = 0; i < nbytes; i++) {
                    unsigned x;
                    sscanf(rest + 2 * i, "%2x", &x);
                    bytes[i] = (char)x;
                }
            }
            states[s] = NULL;
            st = F(fmi2Status(*)(fmi2Component, const char*, size_t, fmi2FMUstate*), "fmi2DeSerializeFMUstate")(
                c, bytes, nbytes, &states[s]);
        } else if (!strcmp(cmd, "cycles")) {
            int n = 0;
            char name[256];
            sscanf(rest, "%d %255s", &n, name);
            long before = 0;
            st = 0;
            for (int i = 0; i < n && !st; i++) {
                if (i == n / 2) before = rss_kb();
                fmi2Component x = F(fmi2Component(*)(const char*, int, const char*, const char*, const callbacks*,
                                                     int, int), "fmi2Instantiate")(name, 1, argv[3], uri, &cb, 0, 0);
                if (!x) st = 3;
                else F(void (*)(fmi2Component), "fmi2FreeInstance")(x);
            }
            snprintf(out, sizeof out, " %ld", rss_kb() - before);
        } else if (!strcmp(cmd, "status")) {
            int v = -1;
            st = F(fmi2Status(*)(fmi2Component, int, int*), "fmi2GetBooleanStatus")(c, 3, &v);
            snprintf(out, sizeof out, " %d", v);
        } else {
            printf("unknown command %s\n", cmd);
            return 2;
        }
        printf("= %s %d%s\n", cmd, st, out);
        fflush(stdout);
    }
    free(bytes);
    printf("END\n");
    return 0;
}
