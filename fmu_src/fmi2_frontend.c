/* FMI 2.0 co-simulation front end in front of pythonfmu's binary.
 *
 * Built per FMU by fmu_src/build.py (system C compiler) as binaries/linux64/<id>.so; pythonfmu's
 * own binary ships beside it as <id>.pythonfmu.so. The generated header FE_TABLE (fe_table.h)
 * holds the model identifier, the GUID, the Python recorded at build time and the variable table
 * of modelDescription.xml. This layer
 *   - loads libpython itself (RTLD_GLOBAL) and starts the interpreter of the recorded environment
 *     unless the process already runs Python (override: GEARBOX_FMU_PYTHON, GEARBOX_FMU_LIBPYTHON);
 *   - keeps the FMI 2.0 co-simulation state machine and checks value references, types,
 *     causality and variability before Python is called: a caller's mistake gives fmi2Error with
 *     a message and leaves the instance as it was;
 *   - reports every error through the host's logger whatever loggingOn says (other messages
 *     follow loggingOn and the categories);
 *   - turns an error logged by the model during fmi2ExitInitializationMode, fmi2Set* or
 *     fmi2SetFMUstate into fmi2Error (pythonfmu 0.7.0 returns OK there);
 *   - hands out its own FMU state handles, so a freed or foreign state is refused, not used;
 *   - keeps a few freed pythonfmu instances for reuse (fmi2Reset gives a fresh Python object):
 *     each pythonfmu fmi2Instantiate re-runs the FMU script and leaks what it allocates there
 *     (about 30 kB), so reuse keeps instantiate/free cycles from growing the process.
 */
#define _GNU_SOURCE
#include <Python.h>

#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ------------------------------------------------------------------ FMI 2.0 types */
typedef void* fmi2Component;
typedef void* fmi2ComponentEnvironment;
typedef void* fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char* fmi2String;
typedef char fmi2Byte;
#define fmi2True 1
#define fmi2False 0
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void* (*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void*);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define EXPORT __attribute__((visibility("default")))

/* variable table entry: type R/I/B/S, causality p(arameter) c(alculatedParameter) i(nput) o(utput)
 * l(ocal) n (independent), variability k(onstant) f(ixed) t(unable) d(iscrete) c(ontinuous),
 * initial e(xact) a(pprox) c(alculated) - (none) */
typedef struct {
    char type, causality, variability, initial;
    const char* name;
    const char* unit;
} fe_var;

#include FE_TABLE /* FE_MODEL_IDENTIFIER FE_GUID FE_PYTHON FE_LIBPYTHON FE_INNER FE_VARS FE_NVR FE_CATEGORIES */

static const char* const fe_categories[] = {FE_CATEGORIES};
#define FE_NCAT (sizeof fe_categories / sizeof fe_categories[0])

/* --------------------------------------------------------------------- instances */
enum {
    M_INSTANTIATED = 1, M_INIT = 2, M_STEP_COMPLETE = 4, M_STEP_FAILED = 8, M_TERMINATED = 16, M_ERROR = 32
};
#define M_ANY_LIVE (M_INSTANTIATED | M_INIT | M_STEP_COMPLETE | M_STEP_FAILED | M_TERMINATED | M_ERROR)
#define M_GET (M_INIT | M_STEP_COMPLETE | M_STEP_FAILED | M_TERMINATED | M_ERROR)
#define M_SET (M_INSTANTIATED | M_INIT | M_STEP_COMPLETE)
#define M_STATUS (M_STEP_COMPLETE | M_STEP_FAILED | M_TERMINATED)

typedef struct fe_state {
    struct fe_state* next;
    struct fe_instance* owner;
    fmi2FMUstate inner;
    int mode; /* the instance's state-machine state when the FMU state was taken (restored with it) */
} fe_state;

/* serialized form: this header (the state-machine state in its last byte), then pythonfmu's bytes */
static const char STATE_MAGIC[4] = {'F', 'E', '2', 'S'};
#define STATE_HEADER 5

/* a pythonfmu instance with the callbacks it was given (it keeps the pointer); pooled when freed */
typedef struct fe_slot {
    fmi2CallbackFunctions cb;
    fmi2Component inner;
    char* resources;
    struct fe_slot* next;
} fe_slot;

#define POOL_MAX 4
static fe_slot* pool;
static int pool_size;
static pthread_mutex_t pool_lock = PTHREAD_MUTEX_INITIALIZER;

/* Native stepping: the model may hand over a C function for its communication step and the
 * arrays it works on (gearbox_native_bind, called from the model's Python during a call of this
 * instance). While only steps and reads follow, fmi2DoStep and fmi2GetReal of outputs run here
 * without Python; any other call (a changed input, a parameter, a state, a reset) switches it off
 * until the model's next step binds again. The field order is the model's (fmu_src/GearRotorBearing.py). */
typedef long long (*fe_step_fn)(double*, double*, double*, double*, double*, double*, double*, double*,
                                long long, long long, long long);
typedef struct {
    fe_step_fn step;
    double *f, *y_a, *p, *tq, *y_b, *w, *tab, *out; /* f = [t_a, t, t_b, h] */
    long long n_p, n_tab, n_out, n_y;
    const int* out_index; /* per value reference: its index in out (a Real output), else -1 */
    long long n_vr;
} fe_native;
#define FE_NATIVE_MAX_Y 64

typedef struct fe_instance {
    char* name;
    fmi2CallbackFunctions host;  /* the host's callbacks (copied) */
    fe_slot* slot;
    fmi2Component inner;
    int mode;
    int initialized; /* fmi2ExitInitializationMode succeeded since instantiation or reset */
    int restored;    /* an initialised FMU state was set into a fresh instance: the host may still run
                        fmi2SetupExperiment .. fmi2ExitInitializationMode (the model keeps the state) */
    int broken;      /* pythonfmu raised (fmi2Fatal): its instance is gone, never call it again */
    int logging_on;
    int n_cat;
    int cat_on[FE_NCAT > 0 ? FE_NCAT : 1];
    int error_logged; /* the model logged an error during the current call */
    fe_state* states;
    fe_native nat;
    int nat_on;                     /* native stepping bound and valid */
    int out_index[FE_NVR > 0 ? FE_NVR : 1];
    double nat_y[FE_NATIVE_MAX_Y];  /* the anchor before a native step (restored if it fails) */
    double in_val[FE_NVR > 0 ? FE_NVR : 1]; /* the inputs' values last set (in_set), to skip equal sets */
    unsigned char in_set[FE_NVR > 0 ? FE_NVR : 1];
    double t_ok;                    /* end of the last successful fmi2DoStep (t_ok_set) */
    int t_ok_set;
} fe_instance;

/* the instance whose call into the model runs on this thread (for gearbox_native_bind) */
static __thread fe_instance* fe_current;

/* pythonfmu's functions */
typedef struct {
    fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions*,
                                 fmi2Boolean, fmi2Boolean);
    void (*FreeInstance)(fmi2Component);
    fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
    fmi2Status (*EnterInitializationMode)(fmi2Component);
    fmi2Status (*ExitInitializationMode)(fmi2Component);
    fmi2Status (*Terminate)(fmi2Component);
    fmi2Status (*Reset)(fmi2Component);
    fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference*, size_t, fmi2Real*);
    fmi2Status (*GetInteger)(fmi2Component, const fmi2ValueReference*, size_t, fmi2Integer*);
    fmi2Status (*GetBoolean)(fmi2Component, const fmi2ValueReference*, size_t, fmi2Boolean*);
    fmi2Status (*GetString)(fmi2Component, const fmi2ValueReference*, size_t, fmi2String*);
    fmi2Status (*SetReal)(fmi2Component, const fmi2ValueReference*, size_t, const fmi2Real*);
    fmi2Status (*SetInteger)(fmi2Component, const fmi2ValueReference*, size_t, const fmi2Integer*);
    fmi2Status (*SetBoolean)(fmi2Component, const fmi2ValueReference*, size_t, const fmi2Boolean*);
    fmi2Status (*SetString)(fmi2Component, const fmi2ValueReference*, size_t, const fmi2String*);
    fmi2Status (*GetFMUstate)(fmi2Component, fmi2FMUstate*);
    fmi2Status (*SetFMUstate)(fmi2Component, fmi2FMUstate);
    fmi2Status (*FreeFMUstate)(fmi2Component, fmi2FMUstate*);
    fmi2Status (*SerializedFMUstateSize)(fmi2Component, fmi2FMUstate, size_t*);
    fmi2Status (*SerializeFMUstate)(fmi2Component, fmi2FMUstate, fmi2Byte*, size_t);
    fmi2Status (*DeSerializeFMUstate)(fmi2Component, const fmi2Byte*, size_t, fmi2FMUstate*);
    fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
    fmi2Status (*GetRealStatus)(fmi2Component, fmi2StatusKind, fmi2Real*);
    void (*finalizePythonInterpreter)(void);
} fe_inner_api;

static fe_inner_api api;
static int api_loaded;
static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;

static void fe_anchor(void) {}

/* ---------------------------------------------------------------------- logging */
static const char* mode_name(int mode) {
    switch (mode) {
    case M_INSTANTIATED: return "Instantiated";
    case M_INIT: return "InitializationMode";
    case M_STEP_COMPLETE: return "StepComplete";
    case M_STEP_FAILED: return "StepFailed";
    case M_TERMINATED: return "Terminated";
    case M_ERROR: return "Error";
    default: return "?";
    }
}

/* Send a message to the host logger as a format string without arguments ('%' doubled). */
static void emit(const fmi2CallbackFunctions* cb, fmi2String name, fmi2Status status, fmi2String category,
                 const char* text) {
    if (!cb || !cb->logger) return;
    char buf[4096];
    size_t j = 0;
    for (size_t i = 0; text[i] && j + 2 < sizeof buf; i++) {
        if (text[i] == '%') buf[j++] = '%';
        buf[j++] = text[i];
    }
    buf[j] = 0;
    cb->logger(cb->componentEnvironment, name ? name : "", status, category, buf);
}

static const char* status_category(fmi2Status s) {
    return s == fmi2Warning ? "logStatusWarning" : s == fmi2Discard ? "logStatusDiscard"
         : s == fmi2Error ? "logStatusError" : s == fmi2Fatal ? "logStatusFatal" : "logAll";
}

/* A front-end message: errors always reach the host, others only with logging on. */
static void fe_log(fe_instance* in, fmi2Status status, const char* fmt, ...) {
    if (status < fmi2Error && !(in && in->logging_on)) return;
    char text[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    emit(in ? &in->host : NULL, in ? in->name : "", status, status_category(status), text);
}

static int category_on(fe_instance* in, fmi2String category) {
    if (in->n_cat == 0) return 1;
    for (size_t k = 0; k < FE_NCAT; k++)
        if (in->cat_on[k] && (!strcmp(fe_categories[k], "logAll") || (category && !strcmp(fe_categories[k], category))))
            return 1;
    return 0;
}

/* The logger pythonfmu calls (it always runs with logging on; the filter is here). */
static void inner_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                         fmi2String message, ...) {
    fe_instance* in = (fe_instance*)env;
    (void)name;
    if (!in) return;
    if (status >= fmi2Error) in->error_logged = 1;
    if (status >= fmi2Error || (in->logging_on && category_on(in, category)))
        emit(&in->host, in->name, status, category, message ? message : "");
}

/* ---------------------------------------------------------------- Python and pythonfmu */
static int load_python(fe_instance* in) {
    int (*is_init)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    void* lib = RTLD_DEFAULT;
    if (!is_init) { /* no Python in the process: load the recorded (or given) libpython globally */
        const char* path = getenv("GEARBOX_FMU_LIBPYTHON");
        if (!path || !*path) path = FE_LIBPYTHON;
        if (!*path) {
            fe_log(in, fmi2Error, "no Python in this process and none recorded at build time: set "
                   "GEARBOX_FMU_LIBPYTHON to a libpython%d.%d shared library", PY_MAJOR_VERSION, PY_MINOR_VERSION);
            return 0;
        }
        lib = dlopen(path, RTLD_NOW | RTLD_GLOBAL);
        if (!lib) {
            fe_log(in, fmi2Error, "cannot load the Python library %s (%s); set GEARBOX_FMU_LIBPYTHON to a "
                   "libpython%d.%d shared library", path, dlerror(), PY_MAJOR_VERSION, PY_MINOR_VERSION);
            return 0;
        }
        is_init = (int (*)(void))dlsym(lib, "Py_IsInitialized");
        if (!is_init) {
            fe_log(in, fmi2Error, "%s is not a Python library (no Py_IsInitialized)", path);
            return 0;
        }
    }
    const char* (*get_version)(void) = (const char* (*)(void))dlsym(lib, "Py_GetVersion");
    char want[16];
    snprintf(want, sizeof want, "%d.%d.", PY_MAJOR_VERSION, PY_MINOR_VERSION);
    if (get_version && strncmp(get_version(), want, strlen(want)) != 0) {
        fe_log(in, fmi2Error, "this FMU was built for Python %d.%d but the process has Python %.10s; set "
               "GEARBOX_FMU_LIBPYTHON to a libpython%d.%d", PY_MAJOR_VERSION, PY_MINOR_VERSION, get_version(),
               PY_MAJOR_VERSION, PY_MINOR_VERSION);
        return 0;
    }
    if (is_init()) return 1; /* a Python host (or one that started Python itself) */

    /* start the interpreter of the recorded environment: sys.prefix, site-packages from its pyvenv.cfg */
    void (*init_config)(PyConfig*) = (void (*)(PyConfig*))dlsym(lib, "PyConfig_InitPythonConfig");
    PyStatus (*set_str)(PyConfig*, wchar_t**, const char*) =
        (PyStatus (*)(PyConfig*, wchar_t**, const char*))dlsym(lib, "PyConfig_SetBytesString");
    PyStatus (*init_from)(const PyConfig*) = (PyStatus (*)(const PyConfig*))dlsym(lib, "Py_InitializeFromConfig");
    void (*clear)(PyConfig*) = (void (*)(PyConfig*))dlsym(lib, "PyConfig_Clear");
    int (*is_exc)(PyStatus) = (int (*)(PyStatus))dlsym(lib, "PyStatus_Exception");
    PyThreadState* (*save_thread)(void) = (PyThreadState * (*)(void)) dlsym(lib, "PyEval_SaveThread");
    if (!init_config || !set_str || !init_from || !clear || !is_exc || !save_thread) {
        fe_log(in, fmi2Error, "the Python library lacks the PyConfig API");
        return 0;
    }
    const char* exe = getenv("GEARBOX_FMU_PYTHON");
    if (!exe || !*exe) exe = FE_PYTHON;
    PyConfig config;
    init_config(&config);
    config.install_signal_handlers = 0; /* the host keeps its signal handlers */
    config.configure_c_stdio = 0;       /* and its C stdio */
    config.parse_argv = 0;
    PyStatus st = set_str(&config, &config.program_name, exe);
    if (!is_exc(st)) st = set_str(&config, &config.executable, exe);
    if (!is_exc(st)) st = init_from(&config);
    clear(&config);
    if (is_exc(st)) {
        fe_log(in, fmi2Error, "cannot start Python for the interpreter %s: %s (set GEARBOX_FMU_PYTHON)", exe,
               st.err_msg ? st.err_msg : "unknown error");
        return 0;
    }
    save_thread(); /* release the GIL: pythonfmu takes it per call (PyGILState_Ensure) */
    return 1;
}

static void at_exit(void) {
    /* pythonfmu 0.7.0 releases its static interpreter state twice at exit (a C++ static destructor,
     * then its library destructor): releasing it once here, first, makes both later releases no-ops */
    if (api.finalizePythonInterpreter) api.finalizePythonInterpreter();
}

static int load_inner(fe_instance* in) {
    pthread_mutex_lock(&load_lock);
    if (api_loaded) {
        pthread_mutex_unlock(&load_lock);
        return 1;
    }
    int ok = 0;
    Dl_info info;
    char path[4096];
    if (!dladdr((void*)&fe_anchor, &info) || !info.dli_fname) {
        fe_log(in, fmi2Error, "cannot find the FMU's binary folder");
        goto done;
    }
    /* stay loaded: the exit handler below and pythonfmu (never unloadable) outlive dlclose */
    dlopen(info.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE);
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char* slash = strrchr(path, '/');
    snprintf(slash ? slash + 1 : path, sizeof path - (size_t)(slash ? slash + 1 - path : 0), "%s", FE_INNER);
    if (!load_python(in)) goto done;
    void* h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        fe_log(in, fmi2Error, "cannot load pythonfmu's binary %s: %s", path, dlerror());
        goto done;
    }
#define SYM(f)                                                                  \
    if (!(*(void**)&api.f = dlsym(h, "fmi2" #f))) {                              \
        fe_log(in, fmi2Error, "pythonfmu's binary %s lacks fmi2" #f, path);     \
        goto done;                                                              \
    }
    SYM(Instantiate) SYM(FreeInstance) SYM(SetupExperiment) SYM(EnterInitializationMode)
    SYM(ExitInitializationMode) SYM(Terminate) SYM(Reset) SYM(GetReal) SYM(GetInteger) SYM(GetBoolean)
    SYM(GetString) SYM(SetReal) SYM(SetInteger) SYM(SetBoolean) SYM(SetString) SYM(GetFMUstate)
    SYM(SetFMUstate) SYM(FreeFMUstate) SYM(SerializedFMUstateSize) SYM(SerializeFMUstate)
    SYM(DeSerializeFMUstate) SYM(DoStep) SYM(GetRealStatus)
#undef SYM
    *(void**)&api.finalizePythonInterpreter = dlsym(h, "finalizePythonInterpreter");
    atexit(at_exit);
    api_loaded = ok = 1;
done:
    pthread_mutex_unlock(&load_lock);
    return ok;
}

/* ------------------------------------------------------------------ checks */
#define FE_BEGIN(fname, mask) FE_BEGIN_IF(fname, mask, 0)
#define FE_BEGIN_IF(fname, mask, also)                                                         \
    fe_instance* in = (fe_instance*)c;                                                        \
    if (!in) return fmi2Error;                                                                \
    if (!(in->mode & (mask)) && !(also)) {                                                    \
        fe_log(in, fmi2Error, "%s is not allowed in state %s", fname, mode_name(in->mode));   \
        return fmi2Error;                                                                     \
    }                                                                                         \
    if (in->broken) {                                                                         \
        fe_log(in, fmi2Error, "%s: the instance failed earlier (see the error above); free it", fname); \
        return fmi2Error;                                                                     \
    }

static const char* type_name(char t) {
    return t == 'R' ? "Real" : t == 'I' ? "Integer" : t == 'B' ? "Boolean" : t == 'S' ? "String" : "?";
}

static const char* causality_name(char c) {
    return c == 'p' ? "parameter" : c == 'c' ? "calculatedParameter" : c == 'i' ? "input" : c == 'o' ? "output"
         : c == 'l' ? "local" : c == 'n' ? "independent" : "?";
}

static const char* variability_name(char v) {
    return v == 'k' ? "constant" : v == 'f' ? "fixed" : v == 't' ? "tunable" : v == 'd' ? "discrete"
         : v == 'c' ? "continuous" : "?";
}

/* Every reference known and of the type; for a set also settable now (causality, variability, state). */
static int check_refs(fe_instance* in, const char* fname, const fmi2ValueReference* vr, size_t nvr,
                      const void* values, char type, int set) {
    if (nvr == 0) return 1;
    if (!vr || !values) {
        fe_log(in, fmi2Error, "%s: %s must not be NULL (nvr = %zu)", fname, vr ? "value" : "vr", nvr);
        return 0;
    }
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= FE_NVR || !FE_VARS[vr[i]].type) {
            fe_log(in, fmi2Error, "%s: unknown value reference %u (vr[%zu])", fname, vr[i], i);
            return 0;
        }
        const fe_var* v = &FE_VARS[vr[i]];
        if (v->type != type) {
            fe_log(in, fmi2Error, "%s: value reference %u is %s of type %s, not %s", fname, vr[i], v->name,
                   type_name(v->type), type_name(type));
            return 0;
        }
        if (!set) continue;
        int ok;
        if (v->variability == 'k') ok = 0;
        else if (in->mode & (M_INSTANTIATED | M_INIT))
            ok = v->causality == 'p' || v->causality == 'i' ||
                 (v->causality == 'l' && (v->initial == 'e' || v->initial == 'a'));
        else ok = v->causality == 'i' || (v->causality == 'p' && v->variability == 't');
        if (!ok) {
            fe_log(in, fmi2Error, "%s: %s (value reference %u) is a %s %s and cannot be set in state %s%s", fname,
                   v->name, vr[i], variability_name(v->variability), causality_name(v->causality),
                   mode_name(in->mode),
                   v->causality == 'p' && v->variability == 'f' ? " (fixed parameters are set before "
                                                                  "fmi2ExitInitializationMode)" : "");
            return 0;
        }
    }
    return 1;
}

/* A status from pythonfmu after a call: a Python exception (fmi2Fatal) breaks only this instance;
 * an error the model logged makes the call an fmi2Error (pythonfmu returns OK for it). */
static fmi2Status after(fe_instance* in, const char* fname, fmi2Status st) {
    if (st >= fmi2Fatal) {
        in->broken = 1;
        in->mode = M_ERROR;
        fe_log(in, fmi2Error, "%s: the Python model raised an exception; the instance cannot go on", fname);
        return fmi2Error;
    }
    if (in->error_logged && st < fmi2Error) return fmi2Error;
    return st;
}

#define CALL(expr) (in->error_logged = 0, fe_current = in, (expr))

/* ------------------------------------------------------------- native stepping */
EXPORT int gearbox_native_bind(const fe_native* a) {
    fe_instance* in = fe_current;
    if (!in || !a || !a->step || !a->f || a->n_y <= 0 || a->n_y > FE_NATIVE_MAX_Y || a->n_vr != FE_NVR ||
        !a->out_index) return 0;
    for (long long i = 0; i < a->n_vr; i++)
        if (a->out_index[i] >= a->n_out) return 0;
    in->nat = *a;
    memcpy(in->out_index, a->out_index, sizeof(int) * FE_NVR);
    in->nat_on = 1;
    return 1;
}

/* a native step from t over H: 1 done, 0 not taken (then the model's own path takes it) */
static int native_step(fe_instance* in, double t, double H) {
    fe_native* n = &in->nat;
    if (!(fabs(t - n->f[1]) <= 1e-9 * fmax(1.0, fabs(t)))) return 0; /* the model reports the mismatch */
    double t_a = n->f[0];
    memcpy(in->nat_y, n->y_a, sizeof(double) * (size_t)n->n_y);
    n->f[2] = t + H;
    if (n->step(n->f, n->y_a, n->p, n->tq, n->y_b, n->w, n->tab, n->out, n->n_p, n->n_tab, n->n_out) == 0) return 1;
    n->f[0] = t_a; /* back to the step's start: the model's path takes it again and reports the failure */
    memcpy(n->y_a, in->nat_y, sizeof(double) * (size_t)n->n_y);
    return 0;
}

/* outputs at vr (of the type checked) from native steps: 1 done, 0 some vr is not an output */
static int native_outputs(fe_instance* in, const fmi2ValueReference* vr, size_t nvr) {
    for (size_t i = 0; i < nvr; i++)
        if (in->out_index[vr[i]] < 0) return 0;
    return 1;
}

/* a fmi2SetReal of inputs to the values they have: nothing to tell the model (native stepping stays) */
static int same_inputs(fe_instance* in, const fmi2ValueReference* vr, size_t nvr, const fmi2Real* value) {
    for (size_t i = 0; i < nvr; i++)
        if (FE_VARS[vr[i]].causality != 'i' || !in->in_set[vr[i]] ||
            memcmp(&in->in_val[vr[i]], &value[i], sizeof(double)) != 0) return 0;
    return 1;
}

static void note_inputs(fe_instance* in, const fmi2ValueReference* vr, size_t nvr, const fmi2Real* value) {
    for (size_t i = 0; i < nvr; i++)
        if (FE_VARS[vr[i]].causality == 'i') {
            in->in_val[vr[i]] = value[i];
            in->in_set[vr[i]] = 1;
        }
}

static void native_off(fe_instance* in, int inputs_too) {
    in->nat_on = 0;
    if (inputs_too) memset(in->in_set, 0, sizeof in->in_set);
}

static fe_state* find_state(fe_instance* in, fmi2FMUstate s) {
    for (fe_state* p = in->states; p; p = p->next)
        if ((void*)p == s) return p;
    return NULL;
}

/* ------------------------------------------------------------- FMI functions */
EXPORT const char* fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char* fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                                      const fmi2String categories[]) {
    FE_BEGIN("fmi2SetDebugLogging", M_ANY_LIVE)
    int on[FE_NCAT > 0 ? FE_NCAT : 1] = {0};
    if (nCategories > 0 && !categories) {
        fe_log(in, fmi2Error, "fmi2SetDebugLogging: categories must not be NULL (nCategories = %zu)", nCategories);
        return fmi2Error;
    }
    for (size_t i = 0; i < nCategories; i++) {
        size_t k = 0;
        while (k < FE_NCAT && !(categories[i] && !strcmp(categories[i], fe_categories[k]))) k++;
        if (k == FE_NCAT) {
            fe_log(in, fmi2Error, "fmi2SetDebugLogging: unknown log category \"%s\"",
                   categories[i] ? categories[i] : "(null)");
            return fmi2Error;
        }
        on[k] = 1;
    }
    in->logging_on = loggingOn != 0;
    in->n_cat = (int)nCategories;
    memcpy(in->cat_on, on, sizeof on);
    return fmi2OK;
}

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    fe_instance tmp;
    memset(&tmp, 0, sizeof tmp);
    tmp.name = (char*)(instanceName ? instanceName : "");
    if (functions) tmp.host = *functions;
    if (!instanceName || !*instanceName) {
        fe_log(&tmp, fmi2Error, "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (!functions || !functions->logger) {
        return NULL; /* nobody to tell */
    }
    if (fmuType != fmi2CoSimulation) {
        fe_log(&tmp, fmi2Error, "fmi2Instantiate: %s supports co-simulation only (fmuType = %d)",
               FE_MODEL_IDENTIFIER, (int)fmuType);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, FE_GUID) != 0) {
        fe_log(&tmp, fmi2Error, "fmi2Instantiate: GUID %s does not match this FMU's %s", fmuGUID ? fmuGUID : "(null)",
               FE_GUID);
        return NULL;
    }
    if (!fmuResourceLocation || !*fmuResourceLocation) {
        fe_log(&tmp, fmi2Error, "fmi2Instantiate: fmuResourceLocation is missing");
        return NULL;
    }
    if (!load_inner(&tmp)) return NULL;
    fe_instance* in = (fe_instance*)calloc(1, sizeof *in);
    if (!in || !(in->name = strdup(instanceName))) {
        free(in);
        fe_log(&tmp, fmi2Error, "fmi2Instantiate: out of memory");
        return NULL;
    }
    in->host = *functions;
    in->logging_on = loggingOn != 0;
    in->mode = M_INSTANTIATED;
    fe_slot* slot = NULL;
    pthread_mutex_lock(&pool_lock); /* a pooled pythonfmu instance of the same resources, if any */
    for (fe_slot** link = &pool; *link; link = &(*link)->next)
        if (!strcmp((*link)->resources, fmuResourceLocation)) {
            slot = *link;
            *link = slot->next;
            pool_size--;
            break;
        }
    pthread_mutex_unlock(&pool_lock);
    if (slot) {
        slot->cb.componentEnvironment = in;
        fmi2Status st = CALL(api.Reset(slot->inner)); /* a fresh Python object */
        if (st >= fmi2Error) slot = NULL; /* left as it is (pythonfmu may have released it) */
    }
    if (!slot) {
        if (!(slot = (fe_slot*)calloc(1, sizeof *slot)) || !(slot->resources = strdup(fmuResourceLocation))) {
            free(slot);
            free(in->name);
            free(in);
            fe_log(&tmp, fmi2Error, "fmi2Instantiate: out of memory");
            return NULL;
        }
        slot->cb = *functions;
        slot->cb.logger = inner_logger;
        slot->cb.componentEnvironment = in;
        slot->cb.stepFinished = NULL;
        slot->inner = CALL(api.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &slot->cb, visible,
                                           fmi2True));
        if (!slot->inner) {
            fe_log(in, fmi2Error, "fmi2Instantiate: the Python model could not be created (see the message above)");
            free(slot->resources);
            free(slot);
            free(in->name);
            free(in);
            return NULL;
        }
    }
    in->slot = slot;
    in->inner = slot->inner;
    return in;
}

static void free_states(fe_instance* in) {
    while (in->states) {
        fe_state* s = in->states;
        in->states = s->next;
        if (!in->broken) api.FreeFMUstate(in->inner, &s->inner);
        free(s);
    }
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    fe_instance* in = (fe_instance*)c;
    if (!in) return;
    free_states(in);
    /* a broken instance is left to leak: pythonfmu released its objects already, freeing would again */
    if (!in->broken) {
        fe_slot* slot = in->slot;
        slot->cb.componentEnvironment = NULL; /* messages of an idle instance go nowhere */
        pthread_mutex_lock(&pool_lock);
        int keep = pool_size < POOL_MAX;
        if (keep) {
            slot->next = pool;
            pool = slot;
            pool_size++;
        }
        pthread_mutex_unlock(&pool_lock);
        if (!keep) {
            api.FreeInstance(slot->inner);
            free(slot->resources);
            free(slot);
        }
    }
    free(in->name);
    free(in);
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                      fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    FE_BEGIN_IF("fmi2SetupExperiment", M_INSTANTIATED, in->restored && in->mode == M_STEP_COMPLETE)
    if (!isfinite(startTime)) {
        fe_log(in, fmi2Error, "fmi2SetupExperiment: startTime = %g s must be finite", startTime);
        return fmi2Error;
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        fe_log(in, fmi2Error, "fmi2SetupExperiment: stopTime = %.17g s must be >= startTime = %.17g s", stopTime,
               startTime);
        return fmi2Error;
    }
    if (toleranceDefined && !(tolerance > 0)) {
        fe_log(in, fmi2Error, "fmi2SetupExperiment: tolerance = %g must be > 0", tolerance);
        return fmi2Error;
    }
    return after(in, "fmi2SetupExperiment",
                 CALL(api.SetupExperiment(in->inner, toleranceDefined, tolerance, startTime, stopTimeDefined,
                                          stopTime)));
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    FE_BEGIN_IF("fmi2EnterInitializationMode", M_INSTANTIATED, in->restored && in->mode == M_STEP_COMPLETE)
    native_off(in, 0);
    fmi2Status st = after(in, "fmi2EnterInitializationMode", CALL(api.EnterInitializationMode(in->inner)));
    if (st <= fmi2Warning) in->mode = M_INIT;
    return st;
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    FE_BEGIN("fmi2ExitInitializationMode", M_INIT)
    native_off(in, 0);
    in->t_ok_set = 0;
    fmi2Status st = after(in, "fmi2ExitInitializationMode", CALL(api.ExitInitializationMode(in->inner)));
    in->restored = 0;
    if (st <= fmi2Warning) {
        in->mode = M_STEP_COMPLETE;
        in->initialized = 1;
    } else {
        in->mode = M_ERROR; /* bad parameters: the message was logged by the model */
    }
    return st;
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c) {
    FE_BEGIN("fmi2Terminate", M_STEP_COMPLETE | M_STEP_FAILED)
    native_off(in, 0);
    fmi2Status st = after(in, "fmi2Terminate", CALL(api.Terminate(in->inner)));
    if (!in->broken) in->mode = M_TERMINATED;
    return st;
}

EXPORT fmi2Status fmi2Reset(fmi2Component c) {
    FE_BEGIN("fmi2Reset", M_ANY_LIVE)
    native_off(in, 1);
    in->t_ok_set = 0;
    fmi2Status st = after(in, "fmi2Reset", CALL(api.Reset(in->inner)));
    if (!in->broken) {
        in->mode = M_INSTANTIATED;
        in->initialized = in->restored = 0;
    }
    return st;
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    FE_BEGIN("fmi2GetReal", M_GET)
    if (!check_refs(in, "fmi2GetReal", vr, nvr, value, 'R', 0)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (in->nat_on && native_outputs(in, vr, nvr)) {
        for (size_t i = 0; i < nvr; i++) value[i] = in->nat.out[in->out_index[vr[i]]];
        return fmi2OK;
    }
    return after(in, "fmi2GetReal", CALL(api.GetReal(in->inner, vr, nvr, value)));
}

EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    FE_BEGIN("fmi2GetInteger", M_GET)
    if (!check_refs(in, "fmi2GetInteger", vr, nvr, value, 'I', 0)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (in->nat_on && native_outputs(in, vr, nvr)) { /* (the model's int() of the output's double) */
        for (size_t i = 0; i < nvr; i++) value[i] = (fmi2Integer)in->nat.out[in->out_index[vr[i]]];
        return fmi2OK;
    }
    return after(in, "fmi2GetInteger", CALL(api.GetInteger(in->inner, vr, nvr, value)));
}

#define GETTER(T, ctype, letter)                                                                       \
    EXPORT fmi2Status fmi2Get##T(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, ctype value[]) { \
        FE_BEGIN("fmi2Get" #T, M_GET)                                                                  \
        if (!check_refs(in, "fmi2Get" #T, vr, nvr, value, letter, 0)) return fmi2Error;                \
        if (nvr == 0) return fmi2OK;                                                                   \
        return after(in, "fmi2Get" #T, CALL(api.Get##T(in->inner, vr, nvr, value)));                   \
    }
GETTER(Boolean, fmi2Boolean, 'B')
GETTER(String, fmi2String, 'S')

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    FE_BEGIN("fmi2SetReal", M_SET)
    if (!check_refs(in, "fmi2SetReal", vr, nvr, value, 'R', 1)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (in->nat_on && same_inputs(in, vr, nvr, value)) return fmi2OK;
    native_off(in, 0);
    fmi2Status st = after(in, "fmi2SetReal", CALL(api.SetReal(in->inner, vr, nvr, value)));
    if (st < fmi2Error) note_inputs(in, vr, nvr, value);
    else memset(in->in_set, 0, sizeof in->in_set); /* the model may have taken part of them */
    return st;
}

#define SETTER(T, ctype, letter)                                                                             \
    EXPORT fmi2Status fmi2Set##T(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const ctype value[]) { \
        FE_BEGIN("fmi2Set" #T, M_SET)                                                                        \
        if (!check_refs(in, "fmi2Set" #T, vr, nvr, value, letter, 1)) return fmi2Error;                      \
        if (nvr == 0) return fmi2OK;                                                                         \
        native_off(in, 0);                                                                                   \
        return after(in, "fmi2Set" #T, CALL(api.Set##T(in->inner, vr, nvr, value)));                         \
    }
SETTER(Integer, fmi2Integer, 'I')
SETTER(Boolean, fmi2Boolean, 'B')

EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                const fmi2String value[]) {
    FE_BEGIN("fmi2SetString", M_SET)
    if (!check_refs(in, "fmi2SetString", vr, nvr, value, 'S', 1)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++)
        if (!value[i]) {
            fe_log(in, fmi2Error, "fmi2SetString: value[%zu] for %s must not be NULL", i, FE_VARS[vr[i]].name);
            return fmi2Error;
        }
    if (nvr == 0) return fmi2OK;
    native_off(in, 0);
    return after(in, "fmi2SetString", CALL(api.SetString(in->inner, vr, nvr, value)));
}

/* ------------------------------------------------------------------ FMU states */
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
    FE_BEGIN("fmi2GetFMUstate", M_ANY_LIVE)
    if (!FMUstate) {
        fe_log(in, fmi2Error, "fmi2GetFMUstate: FMUstate must not be NULL");
        return fmi2Error;
    }
    fe_state* s = NULL;
    if (*FMUstate && !(s = find_state(in, *FMUstate))) {
        fe_log(in, fmi2Error, "fmi2GetFMUstate: *FMUstate is neither NULL nor a live state of this instance");
        return fmi2Error;
    }
    fmi2FMUstate inner = NULL;
    fmi2Status st = after(in, "fmi2GetFMUstate", CALL(api.GetFMUstate(in->inner, &inner)));
    if (st >= fmi2Error || !inner) return st >= fmi2Error ? st : fmi2Error;
    if (s) { /* overwrite the given state */
        api.FreeFMUstate(in->inner, &s->inner);
        s->inner = inner;
        s->mode = in->mode;
        return st;
    }
    if (!(s = (fe_state*)calloc(1, sizeof *s))) {
        api.FreeFMUstate(in->inner, &inner);
        fe_log(in, fmi2Error, "fmi2GetFMUstate: out of memory");
        return fmi2Error;
    }
    s->owner = in;
    s->inner = inner;
    s->mode = in->mode;
    s->next = in->states;
    in->states = s;
    *FMUstate = s;
    return st;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    FE_BEGIN("fmi2SetFMUstate", M_ANY_LIVE)
    fe_state* s = FMUstate ? find_state(in, FMUstate) : NULL;
    if (!s) {
        fe_log(in, fmi2Error, "fmi2SetFMUstate: %s", FMUstate ? "not a live FMU state of this instance (freed, "
               "or from another instance)" : "FMUstate must not be NULL");
        return fmi2Error;
    }
    int was = in->mode;
    native_off(in, 1); /* the model takes other arrays and inputs */
    in->t_ok_set = 0;
    fmi2Status st = after(in, "fmi2SetFMUstate", CALL(api.SetFMUstate(in->inner, s->inner)));
    if (st >= fmi2Error) {
        in->mode = M_ERROR; /* the model could not take the state (it logged why) */
        return st;
    }
    /* the state machine's state travels with the FMU state (as the Reference FMUs copy theirs) */
    in->mode = s->mode;
    in->initialized = (s->mode & (M_STEP_COMPLETE | M_STEP_FAILED | M_TERMINATED)) != 0;
    in->restored = was == M_INSTANTIATED && s->mode == M_STEP_COMPLETE;
    return st;
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
    FE_BEGIN("fmi2FreeFMUstate", M_ANY_LIVE)
    if (!FMUstate || !*FMUstate) return fmi2OK;
    fe_state** link = &in->states;
    while (*link && (void*)*link != *FMUstate) link = &(*link)->next;
    if (!*link) {
        fe_log(in, fmi2Error, "fmi2FreeFMUstate: not a live FMU state of this instance (freed already, or "
               "from another instance)");
        return fmi2Error;
    }
    fe_state* s = *link;
    *link = s->next;
    api.FreeFMUstate(in->inner, &s->inner);
    free(s);
    *FMUstate = NULL;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t* size) {
    FE_BEGIN("fmi2SerializedFMUstateSize", M_ANY_LIVE)
    fe_state* s = FMUstate ? find_state(in, FMUstate) : NULL;
    if (!s || !size) {
        fe_log(in, fmi2Error, "fmi2SerializedFMUstateSize: %s", !size ? "size must not be NULL"
               : "not a live FMU state of this instance");
        return fmi2Error;
    }
    fmi2Status st = after(in, "fmi2SerializedFMUstateSize", CALL(api.SerializedFMUstateSize(in->inner, s->inner, size)));
    if (st < fmi2Error) *size += STATE_HEADER;
    return st;
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                        size_t size) {
    FE_BEGIN("fmi2SerializeFMUstate", M_ANY_LIVE)
    fe_state* s = FMUstate ? find_state(in, FMUstate) : NULL;
    if (!s || !serializedState) {
        fe_log(in, fmi2Error, "fmi2SerializeFMUstate: %s", !serializedState ? "serializedState must not be NULL"
               : "not a live FMU state of this instance");
        return fmi2Error;
    }
    size_t need = 0;
    fmi2Status st = after(in, "fmi2SerializeFMUstate", CALL(api.SerializedFMUstateSize(in->inner, s->inner, &need)));
    if (st >= fmi2Error) return st;
    if (size < need + STATE_HEADER) { /* pythonfmu would copy `size` bytes: refuse a short buffer */
        fe_log(in, fmi2Error, "fmi2SerializeFMUstate: size = %zu bytes but the state needs %zu "
               "(fmi2SerializedFMUstateSize)", size, need + STATE_HEADER);
        return fmi2Error;
    }
    memcpy(serializedState, STATE_MAGIC, sizeof STATE_MAGIC);
    serializedState[4] = (fmi2Byte)s->mode;
    return after(in, "fmi2SerializeFMUstate",
                 CALL(api.SerializeFMUstate(in->inner, s->inner, serializedState + STATE_HEADER, need)));
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                          fmi2FMUstate* FMUstate) {
    FE_BEGIN("fmi2DeSerializeFMUstate", M_ANY_LIVE)
    if (!FMUstate || (!serializedState && size > 0)) {
        fe_log(in, fmi2Error, "fmi2DeSerializeFMUstate: %s must not be NULL", FMUstate ? "serializedState" : "FMUstate");
        return fmi2Error;
    }
    fe_state* s = NULL;
    if (*FMUstate && !(s = find_state(in, *FMUstate))) {
        fe_log(in, fmi2Error, "fmi2DeSerializeFMUstate: *FMUstate is neither NULL nor a live state of this instance");
        return fmi2Error;
    }
    int mode = size >= STATE_HEADER ? (unsigned char)serializedState[4] : 0;
    if (size < STATE_HEADER || memcmp(serializedState, STATE_MAGIC, sizeof STATE_MAGIC) != 0 ||
        !(mode & M_ANY_LIVE) || (mode & (mode - 1))) {
        fe_log(in, fmi2Error, "fmi2DeSerializeFMUstate: these %zu bytes are not a serialized FMU state of %s "
               "(header missing)", size, FE_MODEL_IDENTIFIER);
        return fmi2Error;
    }
    fmi2FMUstate inner = NULL;
    fmi2Status st = after(in, "fmi2DeSerializeFMUstate", CALL(api.DeSerializeFMUstate(
        in->inner, serializedState + STATE_HEADER, size - STATE_HEADER, &inner)));
    if (st >= fmi2Error || !inner) return st >= fmi2Error ? st : fmi2Error;
    if (s) {
        api.FreeFMUstate(in->inner, &s->inner);
        s->inner = inner;
        s->mode = mode;
        return st;
    }
    if (!(s = (fe_state*)calloc(1, sizeof *s))) {
        api.FreeFMUstate(in->inner, &inner);
        fe_log(in, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
        return fmi2Error;
    }
    s->owner = in;
    s->inner = inner;
    s->mode = mode;
    s->next = in->states;
    in->states = s;
    *FMUstate = s;
    return st;
}

/* ------------------------------------------------------------ not supported */
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                               fmi2Real dz[]) {
    (void)u, (void)nu, (void)z, (void)nz, (void)dv, (void)dz;
    FE_BEGIN("fmi2GetDirectionalDerivative", M_GET)
    fe_log(in, fmi2Error, "fmi2GetDirectionalDerivative is not supported (providesDirectionalDerivative=false)");
    return fmi2Error;
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                              const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    FE_BEGIN("fmi2SetRealInputDerivatives", M_SET)
    fe_log(in, fmi2Error, "fmi2SetRealInputDerivatives is not supported (canInterpolateInputs=false)");
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    FE_BEGIN("fmi2GetRealOutputDerivatives", M_STEP_COMPLETE | M_STEP_FAILED | M_TERMINATED)
    fe_log(in, fmi2Error, "fmi2GetRealOutputDerivatives is not supported (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

/* ------------------------------------------------------------------- stepping */
EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                             fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    FE_BEGIN("fmi2DoStep", M_STEP_COMPLETE)
    if (!isfinite(currentCommunicationPoint)) {
        fe_log(in, fmi2Error, "fmi2DoStep: currentCommunicationPoint = %g s must be finite", currentCommunicationPoint);
        return fmi2Error;
    }
    if (!(communicationStepSize > 0) || !isfinite(communicationStepSize)) {
        fe_log(in, fmi2Error, "fmi2DoStep: communication step size %g s must be > 0 and finite",
               communicationStepSize);
        return fmi2Error;
    }
    if (in->nat_on && native_step(in, currentCommunicationPoint, communicationStepSize)) {
        in->t_ok = in->nat.f[1];
        in->t_ok_set = 1;
        return fmi2OK;
    }
    native_off(in, 0); /* the model's step binds it again */
    fmi2Status st = CALL(api.DoStep(in->inner, currentCommunicationPoint, communicationStepSize,
                                    noSetFMUStatePriorToCurrentPoint));
    if (st == fmi2Discard) { /* the model could not compute the step: it logged why */
        in->mode = M_STEP_FAILED;
        native_off(in, 0);
        return st;
    }
    st = after(in, "fmi2DoStep", st);
    if (st <= fmi2Warning) {
        in->t_ok = currentCommunicationPoint + communicationStepSize;
        in->t_ok_set = 1;
    } else {
        native_off(in, 0);
    }
    return st;
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c) {
    FE_BEGIN("fmi2CancelStep", 0)
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value) {
    (void)s, (void)value;
    FE_BEGIN("fmi2GetStatus", M_STATUS)
    fe_log(in, fmi2Error, "fmi2GetStatus: no asynchronous steps (canRunAsynchronuously=false)");
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value) {
    FE_BEGIN("fmi2GetRealStatus", M_STATUS)
    if (s != fmi2LastSuccessfulTime || !value) {
        fe_log(in, fmi2Error, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available");
        return fmi2Error;
    }
    if (in->t_ok_set) { /* steps may have run here without the model seeing them */
        *value = in->t_ok;
        return fmi2OK;
    }
    return after(in, "fmi2GetRealStatus", CALL(api.GetRealStatus(in->inner, s, value)));
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* value) {
    (void)s, (void)value;
    FE_BEGIN("fmi2GetIntegerStatus", M_STATUS)
    fe_log(in, fmi2Error, "fmi2GetIntegerStatus: no integer status is available");
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value) {
    FE_BEGIN("fmi2GetBooleanStatus", M_STATUS)
    if (s != fmi2Terminated || !value) {
        fe_log(in, fmi2Error, "fmi2GetBooleanStatus: only fmi2Terminated is available");
        return fmi2Error;
    }
    /* the model wants to stop once a step could not be computed */
    *value = in->mode == M_STEP_FAILED || in->mode == M_TERMINATED;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* value) {
    (void)s, (void)value;
    FE_BEGIN("fmi2GetStringStatus", M_STATUS)
    fe_log(in, fmi2Error, "fmi2GetStringStatus: no string status is available");
    return fmi2Error;
}
