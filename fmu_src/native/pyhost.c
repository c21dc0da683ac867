/* Find and start a Python interpreter for a pythonfmu FMU, then load pythonfmu's library.
 *
 * Where Python comes from, in this order (the first that loads and is 3.8 or later wins):
 *   1. the host process itself (fmpy, libcosimpy, any Python host): nothing is started or
 *      changed, pythonfmu's library simply loads into it;
 *   2. the library named by the environment variable HALFCAR_LIBPYTHON (when it is set,
 *      only that one: a choice that fails is reported, not replaced by another Python);
 *   3. the libpython of the interpreter that built the FMU (resources/python.txt);
 *   4. the usual system names, newest first (libpython3.14.so.1.0 ... libpython3.8.so.1.0,
 *      libpython3.so), through the dynamic loader's search path.
 * The library is loaded with RTLD_GLOBAL so that pythonfmu's library, loaded next, finds
 * the C API. The interpreter is started with its home set from where the library lives
 * (the recorded home for the build interpreter), the host's environment ignored
 * (PYTHONPATH, PYTHONHOME of another Python must not leak in) and no signal handlers
 * installed (the host owns SIGINT). When the build interpreter runs, the build
 * environment's site-packages that still exist are added, so numba is found.
 */
#define _GNU_SOURCE
#include "pyhost.h"

#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <wchar.h>

/* INNER_NAME, RECORD_NAME, OVERRIDE_ENV and MIN_MINOR are the build's (fmu_src/shim.py
 * states them once and passes them with -D). */
#if !defined(INNER_NAME) || !defined(RECORD_NAME) || !defined(OVERRIDE_ENV) || !defined(MIN_MINOR)
#error "compile through fmu_src/shim.py, which defines INNER_NAME, RECORD_NAME, OVERRIDE_ENV, MIN_MINOR"
#endif
#define MAX_SITE 8

typedef struct {
    char version[16];             /* "3.11" */
    char libpython[PATH_MAX];
    char home[PATH_MAX];
    char site[MAX_SITE][PATH_MAX];
    int nsite;
    int min_minor;                /* oldest Python 3 minor version this FMU's Python code runs on */
} Record;

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static int done;
static void *inner;
static char report[8192];         /* what was tried: logged again on every later failure */

static void note(const char *fmt, ...) {
    size_t used = strlen(report);
    if (used + 2 >= sizeof report) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(report + used, sizeof report - used, fmt, ap);
    va_end(ap);
}

static int is_file(const char *path) {
    struct stat st;
    return stat(path, &st) == 0 && S_ISREG(st.st_mode);
}

/* Folder of this shim (binaries/<platform>), without the trailing slash. */
static int own_dir(char *out, size_t n) {
    Dl_info info;
    char real[PATH_MAX];
    if (!dladdr((void *)&pyhost_load, &info) || !info.dli_fname || !realpath(info.dli_fname, real)) return 0;
    char *slash = strrchr(real, '/');
    if (!slash) return 0;
    *slash = 0;
    snprintf(out, n, "%s", real);
    return 1;
}

static void read_record(const char *dir, Record *r) {
    char path[PATH_MAX + 64], line[PATH_MAX + 32];
    memset(r, 0, sizeof *r);
    snprintf(path, sizeof path, "%s/../../resources/%s", dir, RECORD_NAME);
    FILE *f = fopen(path, "r");
    if (!f) return;
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = 0;
        char *eq = strchr(line, '=');
        if (line[0] == '#' || !eq) continue;
        *eq = 0;
        const char *key = line, *value = eq + 1;
        if (!strcmp(key, "version")) snprintf(r->version, sizeof r->version, "%s", value);
        else if (!strcmp(key, "libpython")) snprintf(r->libpython, sizeof r->libpython, "%s", value);
        else if (!strcmp(key, "home")) snprintf(r->home, sizeof r->home, "%s", value);
        else if (!strcmp(key, "site") && r->nsite < MAX_SITE) snprintf(r->site[r->nsite++], PATH_MAX, "%s", value);
        else if (!strcmp(key, "requires")) sscanf(value, "3.%d", &r->min_minor);
    }
    fclose(f);
    if (r->min_minor < MIN_MINOR) r->min_minor = MIN_MINOR;
}

/* "3.11.7 (main, ...)" -> 3, 11 */
static int parse_version(const char *text, int *major, int *minor) {
    return text && sscanf(text, "%d.%d", major, minor) == 2;
}

/* Load one candidate globally; keep it only if it is a usable Python 3.8+. */
static void *try_libpython(const char *name, const char *why, int min_minor) {
    void *lib = dlopen(name, RTLD_NOW | RTLD_GLOBAL);
    if (!lib) {
        const char *err = dlerror();
        note("  %s (%s): %s\n", name, why, err ? err : "cannot be loaded");
        return NULL;
    }
    const char *(*get_version)(void) = (const char *(*)(void))dlsym(lib, "Py_GetVersion");
    int major = 0, minor = 0;
    if (!get_version || !parse_version(get_version(), &major, &minor)) {
        note("  %s (%s): not a Python library\n", name, why);
        dlclose(lib);
        return NULL;
    }
    if (major != 3 || minor < min_minor) {
        note("  %s (%s): Python %d.%d is not supported by this FMU (3.%d or later needed)\n", name, why, major,
             minor, min_minor);
        dlclose(lib);
        return NULL;
    }
    return lib;
}

static void *find_libpython(const Record *rec) {
    void *lib;
    const char *over = getenv(OVERRIDE_ENV);
    int min = rec->min_minor;
    if (over && *over) return try_libpython(over, OVERRIDE_ENV, min); /* an explicit choice: no fallback */
    if (rec->libpython[0] && (lib = try_libpython(rec->libpython, "the Python that built the FMU", min))) return lib;
    for (int minor = 14; minor >= min; minor--) {
        char name[32];
        snprintf(name, sizeof name, "libpython3.%d.so.1.0", minor);
        if ((lib = try_libpython(name, "system", min))) return lib;
    }
    return try_libpython("libpython3.so", "system", min);
}

/* The installation prefix of a libpython: the nearest parent folder holding lib/python3.X/os.py. */
static int home_of(void *symbol, int major, int minor, char *out, size_t n) {
    Dl_info info;
    char path[PATH_MAX], probe[PATH_MAX + 64];
    if (!dladdr(symbol, &info) || !info.dli_fname || !realpath(info.dli_fname, path)) return 0;
    for (int up = 0; up < 4; up++) {
        char *slash = strrchr(path, '/');
        if (!slash || slash == path) return 0;
        *slash = 0;
        snprintf(probe, sizeof probe, "%s/lib/python%d.%d/os.py", path, major, minor);
        if (is_file(probe)) {
            snprintf(out, n, "%s", path);
            return 1;
        }
    }
    return 0;
}

static int same_file(const char *a, const char *b) {
    char ra[PATH_MAX], rb[PATH_MAX];
    return realpath(a, ra) && realpath(b, rb) && !strcmp(ra, rb);
}

/* Python source that adds the build environment's site-packages (paths quoted safely)
 * before the base installation's: the packages the FMU was built with (numba and the numpy
 * it was installed with) win over the base interpreter's own. The standard library stays
 * first. addsitedir runs the folders' .pth files; what they add moves along. */
static void site_code(const Record *rec, char *out, size_t n) {
    size_t used = (size_t)snprintf(out, n,
                                   "def _halfcar_site(dirs):\n"
                                   "    import site, sys\n"
                                   "    before = list(sys.path)\n"
                                   "    for d in dirs:\n"
                                   "        site.addsitedir(d)\n"
                                   "    added = [d for d in sys.path if d not in before]\n"
                                   "    base = set(site.getsitepackages())\n"
                                   "    at = next((i for i, d in enumerate(before) if d in base), len(before))\n"
                                   "    sys.path[:] = before[:at] + added + before[at:]\n"
                                   "_halfcar_site([");
    for (int i = 0; i < rec->nsite && used < n; i++) {
        if (strpbrk(rec->site[i], "'\\\n")) continue;  /* cannot be quoted simply: skip it */
        used += (size_t)snprintf(out + used, n - used, "'%s',", rec->site[i]);
    }
    if (used < n) snprintf(out + used, n - used, "])\ndel _halfcar_site\n");
}

/* The parts of the C API used here (stable from 3.8 to 3.14), resolved by name. */
typedef const char *(*version_fn)(void);
typedef wchar_t *(*decode_fn)(const char *, size_t *);
typedef void (*set_path_fn)(const wchar_t *);
typedef void (*init_fn)(int);
typedef int (*run_fn)(const char *);
typedef void *(*save_fn)(void);
#define SYM(lib, type, name) type name = (type)dlsym(lib, #name)

/* Start the interpreter in lib (not yet initialized). */
static int start_python(void *lib, const Record *rec, const char *lib_name, pyhost_log_fn log, void *env) {
    SYM(lib, version_fn, Py_GetVersion);
    SYM(lib, decode_fn, Py_DecodeLocale);
    SYM(lib, set_path_fn, Py_SetPythonHome);
    SYM(lib, set_path_fn, Py_SetProgramName);
    SYM(lib, init_fn, Py_InitializeEx);
    SYM(lib, run_fn, PyRun_SimpleString);
    SYM(lib, save_fn, PyEval_SaveThread);
    SYM(lib, int *, Py_IgnoreEnvironmentFlag);
    SYM(lib, int *, Py_NoUserSiteDirectory);
    if (!Py_GetVersion || !Py_DecodeLocale || !Py_SetPythonHome || !Py_SetProgramName || !Py_InitializeEx ||
        !PyRun_SimpleString || !PyEval_SaveThread || !Py_IgnoreEnvironmentFlag || !Py_NoUserSiteDirectory) {
        note("  %s: lacks a function of the Python C API this loader needs\n", lib_name);
        return 0;
    }
    int major = 0, minor = 0;
    parse_version(Py_GetVersion(), &major, &minor);
    char home[PATH_MAX] = "", version[16];
    snprintf(version, sizeof version, "%d.%d", major, minor);
    int built_here = rec->libpython[0] && same_file(lib_name, rec->libpython) && !strcmp(version, rec->version);
    if (built_here && rec->home[0]) snprintf(home, sizeof home, "%s", rec->home);
    else home_of((void *)Py_GetVersion, major, minor, home, sizeof home);

    *Py_IgnoreEnvironmentFlag = 1;  /* the host's PYTHONPATH/PYTHONHOME may belong to another Python */
    *Py_NoUserSiteDirectory = 1;
    if (home[0]) {
        char program[PATH_MAX + 32];
        snprintf(program, sizeof program, "%s/bin/python%s", home, version);
        /* Python keeps these pointers: they live as long as the process. */
        Py_SetProgramName(Py_DecodeLocale(program, NULL));
        Py_SetPythonHome(Py_DecodeLocale(home, NULL));
    }
    Py_InitializeEx(0);             /* 0: no signal handlers; the host owns SIGINT */
    int with_site = 0;
    if (built_here && rec->nsite) {
        char code[MAX_SITE * (PATH_MAX + 4) + 1024];
        site_code(rec, code, sizeof code);
        with_site = PyRun_SimpleString(code) == 0;
    }
    PyEval_SaveThread();            /* pythonfmu takes the GIL per call (PyGILState_Ensure) */
    char message[PATH_MAX * 2 + 256];
    snprintf(message, sizeof message,
             "started Python %s from %s (home %s)%s", version, lib_name, home[0] ? home : "as compiled in",
             with_site ? "; the build environment's packages are on sys.path"
                       : "; standard library only (the build environment's packages are not used)");
    log(env, 0, message);
    return 1;
}

static void release_inner(void) {
    /* pythonfmu releases its interpreter state twice at exit (a static shared_ptr and a
       destructor function, see fmu_src/binary.py): release it once, now, before either. */
    void (*release)(void) = inner ? (void (*)(void))dlsym(inner, "finalizePythonInterpreter") : NULL;
    if (release) release();
}

static void *load_once(pyhost_log_fn log, void *env) {
    char dir[PATH_MAX], path[PATH_MAX + 64];
    Record rec;
    if (!own_dir(dir, sizeof dir)) {
        note("cannot locate this FMU binary's folder (dladdr)\n");
        return NULL;
    }
    read_record(dir, &rec);
    int (*initialized)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (!initialized) {
        note("no Python in this process; tried, in order:\n");
        void *lib = find_libpython(&rec);
        if (!lib) {
            note("set %s to the path of a libpython3.X.so (3.%d or later)", OVERRIDE_ENV, rec.min_minor);
            return NULL;
        }
        initialized = (int (*)(void))dlsym(lib, "Py_IsInitialized");
    } else {
        /* The host's own Python: usable only if this FMU's Python code runs on it. */
        const char *(*get_version)(void) = (const char *(*)(void))dlsym(RTLD_DEFAULT, "Py_GetVersion");
        int major = 0, minor = 0;
        if (!get_version || !parse_version(get_version(), &major, &minor) || major != 3 || minor < rec.min_minor) {
            note("the host's Python %d.%d is not supported by this FMU (3.%d or later needed)", major, minor,
                 rec.min_minor);
            return NULL;
        }
    }
    if (!initialized()) {
        /* Started here, whether found above or linked by a host that has not started it. */
        Dl_info info;
        void *lib = dladdr((void *)initialized, &info) ? dlopen(info.dli_fname, RTLD_NOW | RTLD_GLOBAL) : NULL;
        if (!lib || !start_python(lib, &rec, info.dli_fname, log, env)) {
            note("libpython could not be started\n");
            return NULL;
        }
    }
    snprintf(path, sizeof path, "%s/%s", dir, INNER_NAME);
    void *handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
        const char *err = dlerror();
        note("cannot load %s: %s", path, err ? err : "unknown error");
        return NULL;
    }
    return handle;
}

void *pyhost_load(pyhost_log_fn log, void *env) {
    pthread_mutex_lock(&lock);
    if (!done) {
        done = 1;
        inner = load_once(log, env);
        if (inner) atexit(release_inner);  /* after pythonfmu's own exit handlers: runs before them */
    }
    void *result = inner;
    pthread_mutex_unlock(&lock);
    if (!result) log(env, 1, report);
    return result;
}
