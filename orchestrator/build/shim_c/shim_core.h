/*
 * shim_core.h -- the FMI-version-independent part of the loader shim of our PythonFMU FMUs
 * (orchestrator/build/shim.py compiles it with shim_fmi2.c or the generated FMI 3.0 front).
 *
 * Layout inside a shimmed FMU:
 *   binaries/<platform>/<modelIdentifier>.so            the shim (libc only; no undefined Py_* symbol)
 *   binaries/<platform>/<modelIdentifier>.pythonfmu.so  PythonFMU's (or pythonfmu3's) export library
 *   resources/pythonfmu_shim.cfg                        key=value lines written at build time (paths of
 *                                                       the build machine): libpython, executable, home,
 *                                                       site (repeatable), version (X.Y), hint
 *
 * At the first instantiation, under a mutex:
 *   1. Python: if Py_IsInitialized is visible in the process (a Python host, or an FMU of ours loaded
 *      before), the FMU uses that interpreter.  Otherwise the shim dlopens $IQV_LIBPYTHON or the recorded
 *      libpython with RTLD_GLOBAL, checks its version against the Python.h it was compiled with, and
 *      starts it with a PyConfig: program name = $IQV_PYTHON or the build venv's python (so sys.prefix
 *      is that venv),
 *      no environment variables, no user site, no signal handlers; then it releases the GIL.  It never
 *      finalises that interpreter (PythonFMU, seeing it initialised, does not either).
 *   2. It dlopens the export library and forwards every FMI call to it.
 *   3. The exit order (docs/design.md, trap F12): PythonFMU keeps its interpreter state in a static
 *      std::shared_ptr<PyState> and resets it again from an ELF destructor (finalizePythonInterpreter).
 *      exit() runs the shared_ptr's destructor first (an atexit entry: the 128-byte block is freed), then
 *      _dl_fini runs that ELF destructor, which releases the dead shared_ptr once more: an atomic
 *      decrement inside the freed block, i.e. of glibc's free-list pointer ("free(): corrupted unsorted
 *      chunks" or "corrupted double-linked list" at the next malloc/free that walks the list).  dlclose()
 *      does not help: the export library has STB_GNU_UNIQUE symbols, so glibc never unloads it.  The
 *      shim registers, after the export library's constructors ran, an atexit handler that calls the
 *      library's own finalizePythonInterpreter(); exit() runs handlers last-registered-first, so the
 *      shared_ptr is reset while it is alive and the later calls find it empty.  The shim is linked
 *      -z nodelete, so that handler stays mapped after a host's dlclose().
 *   4. When Python (or the export library) cannot be loaded, instantiation returns NULL after one line
 *      through the host's logger (stderr when it gave none) naming the Python needed, IQV_LIBPYTHON and
 *      the native build.
 *
 * Python.h is used for the PyConfig layout and the prototypes only: every Py_* function is looked up with
 * dlsym, and the shim links no libpython.
 */
#ifndef IQV_SHIM_CORE_H
#define IQV_SHIM_CORE_H
#define _GNU_SOURCE
#include <Python.h>

#include <dlfcn.h>
#include <errno.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define SHIM_CFG_NAME "pythonfmu_shim.cfg"
#define SHIM_MAX_SITES 8
#define SHIM_MSG_LEN 2048

typedef enum { SHIM_OK = 0, SHIM_RETRY = 1, SHIM_FINAL = 2 } ShimStatus;

typedef struct {
    char libpython[PATH_MAX], executable[PATH_MAX], home[PATH_MAX], version[32], hint[512];
    char site[SHIM_MAX_SITES][PATH_MAX];
    int n_site;
} ShimConfig;

/* -- the exit-order fix ------------------------------------------------------------------------- */
static void (*shim_backend_finalize)(void);
static int shim_exit_fix_registered;

static void shim_finalize_first(void)
{
    if (shim_backend_finalize) shim_backend_finalize();
}

/* -- helpers ------------------------------------------------------------------------------------ */
static void shim_fail(char *out, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(out, SHIM_MSG_LEN, fmt, ap);
    va_end(ap);
}

static int shim_hex(int c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* file:///a/b%20c, file:/a/b, file://localhost/a/b or a plain path (FMI 3.0) -> /a/b c, no trailing slash */
static int shim_uri_to_path(const char *uri, char *out, size_t n)
{
    const char *p = uri;
    size_t k = 0;
    if (uri == NULL || *uri == '\0') return 0;
    if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
    else if (strncmp(p, "file:///", 8) == 0) p += 7;
    else if (strncmp(p, "file:/", 6) == 0) p += 5;
    for (; *p && k + 1 < n; p++) {
        if (*p == '%' && shim_hex(p[1]) >= 0 && shim_hex(p[2]) >= 0) {
            out[k++] = (char)(shim_hex(p[1]) * 16 + shim_hex(p[2]));
            p += 2;
        } else {
            out[k++] = *p;
        }
    }
    out[k] = '\0';
    while (k > 1 && out[k - 1] == '/') out[--k] = '\0';
    return k > 0;
}

static void shim_copy_value(char *dst, size_t n, const char *src)
{
    size_t len = strcspn(src, "\r\n");
    if (len >= n) len = n - 1;
    memcpy(dst, src, len);
    dst[len] = '\0';
}

/* 1 and the config, or 0 (the file cannot be opened) */
static int shim_read_config(const char *resources, ShimConfig *cfg)
{
    char path[PATH_MAX + 64], line[PATH_MAX + 64];
    FILE *f;
    memset(cfg, 0, sizeof *cfg);
    snprintf(path, sizeof path, "%s/%s", resources, SHIM_CFG_NAME);
    f = fopen(path, "r");
    if (f == NULL) return 0;
    while (fgets(line, sizeof line, f)) {
        char *eq = strchr(line, '=');
        if (line[0] == '#' || eq == NULL) continue;
        *eq = '\0';
        if (strcmp(line, "libpython") == 0) shim_copy_value(cfg->libpython, sizeof cfg->libpython, eq + 1);
        else if (strcmp(line, "executable") == 0) shim_copy_value(cfg->executable, sizeof cfg->executable, eq + 1);
        else if (strcmp(line, "home") == 0) shim_copy_value(cfg->home, sizeof cfg->home, eq + 1);
        else if (strcmp(line, "version") == 0) shim_copy_value(cfg->version, sizeof cfg->version, eq + 1);
        else if (strcmp(line, "hint") == 0) shim_copy_value(cfg->hint, sizeof cfg->hint, eq + 1);
        else if (strcmp(line, "site") == 0 && cfg->n_site < SHIM_MAX_SITES)
            shim_copy_value(cfg->site[cfg->n_site++], PATH_MAX, eq + 1);
    }
    fclose(f);
    return 1;
}

static int shim_exists(const char *p) { return p && *p && access(p, F_OK) == 0; }

/* the folder and the file name without its last suffix of this shared object */
static int shim_own_path(char *dir, size_t n_dir, char *stem, size_t n_stem)
{
    Dl_info info;
    const char *base, *dot;
    char *slash;
    if (!dladdr((void *)&shim_own_path, &info) || info.dli_fname == NULL) return 0;
    snprintf(dir, n_dir, "%s", info.dli_fname);
    slash = strrchr(dir, '/');
    if (slash == NULL) return 0;
    *slash = '\0';
    base = strrchr(info.dli_fname, '/') + 1;
    dot = strrchr(base, '.');
    snprintf(stem, n_stem, "%.*s", (int)(dot ? (size_t)(dot - base) : strlen(base)), base);
    return 1;
}

/* -- the interpreter ---------------------------------------------------------------------------- */
#define SHIM_PYSYM(lib, name) ((__typeof__(&name))dlsym((lib), #name))

static ShimStatus shim_start_python(void *lib, const ShimConfig *cfg, char *err)
{
    __typeof__(&Py_IsInitialized) is_init = SHIM_PYSYM(lib, Py_IsInitialized);
    __typeof__(&Py_GetVersion) get_version = SHIM_PYSYM(lib, Py_GetVersion);
    __typeof__(&PyConfig_InitPythonConfig) cfg_init = SHIM_PYSYM(lib, PyConfig_InitPythonConfig);
    __typeof__(&PyConfig_SetBytesString) cfg_set = SHIM_PYSYM(lib, PyConfig_SetBytesString);
    __typeof__(&PyConfig_Clear) cfg_clear = SHIM_PYSYM(lib, PyConfig_Clear);
    __typeof__(&Py_InitializeFromConfig) init = SHIM_PYSYM(lib, Py_InitializeFromConfig);
    __typeof__(&PyStatus_Exception) is_exc = SHIM_PYSYM(lib, PyStatus_Exception);
    __typeof__(&PyRun_SimpleStringFlags) run = SHIM_PYSYM(lib, PyRun_SimpleStringFlags);
    __typeof__(&PyEval_SaveThread) save = SHIM_PYSYM(lib, PyEval_SaveThread);
    char want[16];
    const char *have;
    PyConfig pc;
    PyStatus st;
    int i;

    if (!is_init || !get_version) {
        shim_fail(err, "the Python library in this process has no Py_IsInitialized/Py_GetVersion");
        return SHIM_FINAL;
    }
    if (is_init()) return SHIM_OK; /* a Python host, or an FMU of ours loaded before: use that interpreter */
    snprintf(want, sizeof want, "%d.%d.", PY_MAJOR_VERSION, PY_MINOR_VERSION);
    have = get_version();
    if (have == NULL || strncmp(have, want, strlen(want)) != 0) {
        shim_fail(err, "this PythonFMU FMU was built for Python %d.%d and the libpython in this process is %.20s "
                       "(set IQV_LIBPYTHON to a libpython%d.%d.so, or %s)", PY_MAJOR_VERSION, PY_MINOR_VERSION,
                  have ? have : "?", PY_MAJOR_VERSION, PY_MINOR_VERSION,
                  cfg->hint[0] ? cfg->hint : "use a native build of this FMU");
        return SHIM_FINAL;
    }
    if (!cfg_init || !cfg_set || !cfg_clear || !init || !is_exc || !run || !save) {
        shim_fail(err, "the loaded libpython lacks the PyConfig initialisation API");
        return SHIM_FINAL;
    }
    cfg_init(&pc);
    pc.install_signal_handlers = 0; /* the host's signals stay the host's */
    pc.use_environment = 0;         /* the host user's PYTHONPATH/PYTHONHOME are not this FMU's */
    pc.user_site_directory = 0;
    pc.parse_argv = 0;
    memset(&st, 0, sizeof st); /* PyStatus_Ok() */
    if (shim_exists(cfg->executable)) {
        /* getpath finds <venv>/pyvenv.cfg next to it: sys.prefix is the build venv, as in its python */
        st = cfg_set(&pc, &pc.program_name, cfg->executable);
    } else if (shim_exists(cfg->home)) {
        st = cfg_set(&pc, &pc.home, cfg->home);
    } /* else: the prefix that libpython was built with (another machine's Python, via IQV_LIBPYTHON) */
    if (is_exc(st)) {
        shim_fail(err, "PyConfig: %s", st.err_msg ? st.err_msg : "error");
        cfg_clear(&pc);
        return SHIM_FINAL;
    }
    st = init(&pc);
    cfg_clear(&pc);
    if (is_exc(st)) {
        shim_fail(err, "starting Python failed: %s", st.err_msg ? st.err_msg : "error");
        return SHIM_FINAL;
    }
    for (i = 0; i < cfg->n_site; i++) {
        char code[PATH_MAX + 64];
        /* the build refuses site paths with a quote, a backslash or a newline */
        if (strchr(cfg->site[i], '\'') || strchr(cfg->site[i], '\\')) continue;
        snprintf(code, sizeof code, "import site\nsite.addsitedir('%s')\n", cfg->site[i]);
        run(code, NULL);
    }
    save(); /* release the GIL for good: PythonFMU takes it (PyGILState_Ensure) in every call */
    return SHIM_OK;
}

/* -- loading ------------------------------------------------------------------------------------ */
/* Load Python (if needed) and the export library, register the exit-order fix; *handle = the export
 * library.  SHIM_FINAL: a missing or unusable Python (stays so for this process); SHIM_RETRY: something
 * the next instantiation may get right (e.g. a wrong resource location). */
static ShimStatus shim_load_backend(const char *resource_location, void **handle, char *err)
{
    char resources[PATH_MAX + 32], dir[PATH_MAX], stem[256], lib[PATH_MAX + 300];
    const char *override = getenv("IQV_LIBPYTHON");
    void *py, *h;
    ShimConfig cfg;
    ShimStatus st;

    *handle = NULL;
    if (!shim_own_path(dir, sizeof dir, stem, sizeof stem)) {
        shim_fail(err, "the FMU's binary cannot find its own path (dladdr)");
        return SHIM_FINAL;
    }
    if (!shim_uri_to_path(resource_location, resources, sizeof resources) || !shim_read_config(resources, &cfg)) {
        /* a host that passes no (or a wrong) resource location: the FMU's own resources folder */
        snprintf(resources, sizeof resources, "%s/../../resources", dir);
        if (!shim_read_config(resources, &cfg)) {
            shim_fail(err, "cannot read resources/%s (resource location %s)", SHIM_CFG_NAME,
                      resource_location ? resource_location : "not given");
            return SHIM_RETRY;
        }
    }
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized") != NULL) {
        py = RTLD_DEFAULT; /* Python is in the process's global scope already */
    } else {
        const char *path = (override && *override) ? override : cfg.libpython;
        py = dlopen(path, RTLD_NOW | RTLD_GLOBAL);
        if (py == NULL) {
            const char *e = dlerror();
            shim_fail(err, "this PythonFMU FMU needs Python %s (%s) with the packages of %s, and it cannot be "
                           "loaded here (%s): install that Python, set IQV_LIBPYTHON=/path/to/libpython%s.so (and "
                           "IQV_PYTHON=/path/to/venv/bin/python of a venv with numpy), or %s",
                      cfg.version, path, cfg.executable[0] ? cfg.executable : "its build", e ? e : "?", cfg.version,
                      cfg.hint[0] ? cfg.hint : "use a native build of this FMU");
            return SHIM_FINAL;
        }
    }
    if (getenv("IQV_PYTHON") && *getenv("IQV_PYTHON"))
        snprintf(cfg.executable, sizeof cfg.executable, "%s", getenv("IQV_PYTHON"));
    st = shim_start_python(py, &cfg, err);
    if (st != SHIM_OK) return st;

    snprintf(lib, sizeof lib, "%s/%s.pythonfmu.so", dir, stem);
    h = dlopen(lib, RTLD_NOW | RTLD_LOCAL);
    if (h == NULL) {
        const char *e = dlerror();
        shim_fail(err, "cannot load the PythonFMU library %s: %s", lib, e ? e : "?");
        return SHIM_FINAL;
    }
    /* Registered after the export library's constructors registered its static destructors, so exit()
     * runs it before them (last registered, first run). */
    shim_backend_finalize = (void (*)(void))dlsym(h, "finalizePythonInterpreter");
    if (shim_backend_finalize && !shim_exit_fix_registered) {
        atexit(shim_finalize_first);
        shim_exit_fix_registered = 1;
    }
    *handle = h;
    return SHIM_OK;
}

/* Load once per process: the export library with its functions bound (bind() fills the front's table),
 * or NULL and the reason in msg (a final reason is repeated for every later instantiation). */
static pthread_mutex_t shim_lock = PTHREAD_MUTEX_INITIALIZER;
static void *shim_handle;
static char shim_failure[SHIM_MSG_LEN];

static void *shim_ensure_loaded(const char *resource_location, int (*bind)(void *, char *), char *msg)
{
    void *h = NULL;
    ShimStatus st;
    pthread_mutex_lock(&shim_lock);
    msg[0] = '\0';
    if (shim_handle == NULL && shim_failure[0] == '\0') {
        st = shim_load_backend(resource_location, &h, msg);
        if (st == SHIM_OK && !bind(h, msg)) st = SHIM_FINAL;
        if (st == SHIM_OK) shim_handle = h;
        else if (st == SHIM_FINAL) snprintf(shim_failure, sizeof shim_failure, "%s", msg);
    } else if (shim_handle == NULL) {
        snprintf(msg, SHIM_MSG_LEN, "%s", shim_failure);
    }
    h = shim_handle;
    pthread_mutex_unlock(&shim_lock);
    return h;
}

#endif
