/*
 * The process boundary: one instance served by a worker process of its own (channel.h).
 *
 * Why shared memory and a futex (an event on Windows): a crane step makes six calls, and a call
 * through a pipe or a socket costs two system calls and a copy each way. Here an answer that
 * comes within HOST_SPIN_NS is seen without any system call, and a side that waits longer sleeps
 * until the other wakes it; it is woken only if it sleeps, so a busy exchange makes none.
 *
 * Lifetimes. The worker dies with its host: it holds the read end of a pipe whose only write end
 * is the host's (close-on-exec, so no other child holds it), and a thread of the worker ends the
 * process once that end reads end-of-file, however the host ended (SIGKILL included).
 * PR_SET_PDEATHSIG would not do: it fires when the host's *thread* that started the worker ends,
 * and hosts instantiate from threads that end. On Windows a job object kills the worker when the
 * host's last handle to it closes. The host looks at whether the worker still lives every
 * POLL_MS while it waits, so a worker that crashes or exits turns the pending call into an
 * error at once; a call that takes longer than GANTRY_CRANE_FMUS_CALL_TIMEOUT has its worker
 * killed. The shared memory has no name (memfd_create; an unnamed file mapping on Windows):
 * no other process of the user can open it, and nothing is left behind when both sides are gone.
 */
#ifndef _WIN32
#define _GNU_SOURCE /* memfd, pipe2, strerror_r */
#endif
#include "channel.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#else
#include <fcntl.h>
#include <linux/futex.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>
extern char **environ;
#endif

/* How long a side spins before it sleeps [ns]. The host spins for an answer while its worker
   works: a crane step's calls take less. A worker spins only briefly for the next call: with two
   FMUs' workers and the host on two cores, a worker that spun between its calls took the core
   the other worker needed (bench/separate_process.py: E1 through the master 4.4 times the
   in-process run with 50 us, 2 to 3 times with 5 us). */
#define HOST_SPIN_NS 50000
#define WORKER_SPIN_NS 5000
#define POLL_MS 20        /* a sleeping host looks this often whether its worker still lives */
#define END_SECONDS 5.0   /* a worker asked to end is killed after this long */

void *channelNext(Shared *shared, size_t *at, size_t bytes) {
    size_t start = (*at + 7) & ~(size_t)7;
    if (start > CHANNEL_DATA || bytes > CHANNEL_DATA - start) return NULL;
    *at = start + bytes;
    return shared->data + start;
}

int channelPutText(Shared *shared, size_t *at, const char *text, uint64_t *length) {
    size_t n = text ? strlen(text) + 1 : 0;
    char *piece = (char *)channelNext(shared, at, n);
    if (!piece) return 0;
    if (n) memcpy(piece, text, n);
    *length = n;
    return 1;
}

const char *channelTakeText(Shared *shared, size_t *at, uint64_t length) {
    const char *piece = (const char *)channelNext(shared, at, (size_t)length);
    return length && piece ? piece : NULL;
}

static uint32_t load(volatile uint32_t *word) { return __atomic_load_n(word, __ATOMIC_SEQ_CST); }
static void store(volatile uint32_t *word, uint32_t value) { __atomic_store_n(word, value, __ATOMIC_SEQ_CST); }

static void relax(void) {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
}

/* --- time, sleeping and waking, per platform --- */

#ifdef _WIN32
static uint64_t nowNs(void) {
    static LARGE_INTEGER frequency;
    LARGE_INTEGER count;
    if (!frequency.QuadPart) QueryPerformanceFrequency(&frequency);
    QueryPerformanceCounter(&count);
    return (uint64_t)((double)count.QuadPart * 1e9 / (double)frequency.QuadPart);
}

/* Sleeps on ``event`` (the signal that ``word`` changed) for ``ms`` (INFINITE: no limit). */
static void sleepOn(volatile uint32_t *word, uint32_t seen, intptr_t event, DWORD ms) {
    (void)word, (void)seen;
    WaitForSingleObject((HANDLE)event, ms);
}

static void wakeOn(volatile uint32_t *word, intptr_t event) {
    (void)word;
    SetEvent((HANDLE)event);
}
#define FOREVER INFINITE
#else
static uint64_t nowNs(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint64_t)t.tv_sec * 1000000000u + (uint64_t)t.tv_nsec;
}

static void sleepOn(volatile uint32_t *word, uint32_t seen, intptr_t event, long ms) {
    (void)event;
    struct timespec limit = {ms / 1000, (ms % 1000) * 1000000L};
    syscall(SYS_futex, word, FUTEX_WAIT, seen, ms < 0 ? NULL : &limit, NULL, 0); /* shared: not FUTEX_PRIVATE */
}

static void wakeOn(volatile uint32_t *word, intptr_t event) {
    (void)event;
    syscall(SYS_futex, word, FUTEX_WAKE, 1, NULL, NULL, 0);
}
#define FOREVER (-1)
#endif

/* Waits until ``*word`` is no longer ``seen``: 1 then; 0 as soon as ``alive`` (asked every
   POLL_MS while asleep; NULL: wait for ever) says the other side is gone. ``*sleeps`` tells the
   other side to wake this one. */
static int await(volatile uint32_t *word, uint32_t seen, volatile uint32_t *sleeps, intptr_t event,
                 int (*alive)(void *), void *context) {
    uint64_t start = nowNs(), spin = alive ? HOST_SPIN_NS : WORKER_SPIN_NS;
    do {
        for (int i = 0; i < 64; i++) {
            if (load(word) != seen) return 1;
            relax();
        }
    } while (nowNs() - start < spin);
    for (;;) {
        store(sleeps, 1);
        if (load(word) != seen) {
            store(sleeps, 0);
            return 1;
        }
        sleepOn(word, seen, event, alive ? POLL_MS : FOREVER);
        store(sleeps, 0);
        if (load(word) != seen) return 1;
        if (alive && !alive(context)) return 0;
    }
}

/* Bumps ``*word`` and wakes the other side if it sleeps (both seq_cst: either the sleeper sees
   the new value before it sleeps, or this sees that it sleeps). */
static void post(volatile uint32_t *word, volatile uint32_t *sleeps, intptr_t event) {
    store(word, load(word) + 1);
    if (load(sleeps)) wakeOn(word, event);
}

static void copyText(char *out, size_t size, const char *text) {
    size_t n = text ? strlen(text) : 0;
    if (n >= size) n = size - 1;
    if (n) memcpy(out, text, n);
    out[n] = '\0';
}

/* --- the host's side --- */

struct Channel {
    Shared *shared;
    double timeout;        /* [s] of one call, 0: none */
    uint64_t deadline;     /* [ns] of the pending call */
    int gone;              /* the worker died or was killed: every call fails */
    volatile uint32_t busy; /* a call is under way (FMI allows one at a time per instance) */
    int reaped;
    char death[2 * CHANNEL_TEXT + 512];
#ifdef _WIN32
    HANDLE mapping, process, job, toWorker, toHost;
    DWORD pid;
#else
    pid_t pid;
    int lifeline;          /* the write end of the worker's lifeline */
#endif
};

Shared *channelShared(Channel *channel) { return channel->shared; }

int channelPid(const Channel *channel) { return (int)channel->pid; }

static void describeDeath(Channel *c, const char *how) {
    c->shared->lastWords[sizeof(c->shared->lastWords) - 1] = c->shared->text[sizeof(c->shared->text) - 1] = '\0';
    const char *said = c->shared->lastWords[0] ? c->shared->lastWords : c->shared->text;
    snprintf(c->death, sizeof(c->death), "the worker process of this instance (pid %d) %s; %s%s%s", (int)c->pid, how,
             said[0] ? "its last message: \"" : "it left no message", said, said[0] ? "\"" : "");
    c->gone = 1;
}

#ifdef _WIN32
static intptr_t hostEvent(const Channel *c) { return (intptr_t)c->toHost; }
static intptr_t workerEvent(const Channel *c) { return (intptr_t)c->toWorker; }

static void killWorker(Channel *c) { TerminateProcess(c->process, 137); }

/* Whether the worker still runs; if not, why not (its exit code), after ``wait`` [s] at most. */
static int running(Channel *c, double wait) {
    if (c->reaped) return 0;
    if (WaitForSingleObject(c->process, (DWORD)(wait * 1000)) != WAIT_OBJECT_0) return 1;
    DWORD code = 0;
    GetExitCodeProcess(c->process, &code);
    char how[128];
    if (code >= 0xC0000000u)
        snprintf(how, sizeof(how), "crashed (exception 0x%08lX)", (unsigned long)code);
    else
        snprintf(how, sizeof(how), "exited with status %lu", (unsigned long)code);
    if (!c->gone) describeDeath(c, how);
    c->reaped = 1;
    return 0;
}
#else
static intptr_t hostEvent(const Channel *c) { (void)c; return 0; }
static intptr_t workerEvent(const Channel *c) { (void)c; return 0; }

static void killWorker(Channel *c) { kill(c->pid, SIGKILL); }

static const char *signalName(int number) {
    switch (number) {
    case SIGSEGV: return "SIGSEGV, a segmentation fault";
    case SIGABRT: return "SIGABRT, an abort";
    case SIGBUS: return "SIGBUS, a bus error";
    case SIGFPE: return "SIGFPE, an arithmetic fault";
    case SIGILL: return "SIGILL, an illegal instruction";
    case SIGKILL: return "SIGKILL";
    case SIGTERM: return "SIGTERM";
    default: return NULL;
    }
}

/* Whether the worker still runs; if not, reaps it and says why, after ``wait`` [s] at most. */
static int running(Channel *c, double wait) {
    if (c->reaped) return 0;
    uint64_t until = nowNs() + (uint64_t)(wait * 1e9);
    for (;;) {
        int status = 0;
        pid_t got = waitpid(c->pid, &status, WNOHANG);
        if (got == 0) {
            if (nowNs() >= until) return 1;
            struct timespec pause = {0, 2000000L};
            nanosleep(&pause, NULL);
            continue;
        }
        if (got < 0 && errno == EINTR) continue;
        char how[160];
        if (got < 0)  /* ECHILD: the host ignores SIGCHLD, or its own handler reaped the worker */
            snprintf(how, sizeof(how), "has ended (its exit status went to the host's own handling of SIGCHLD)");
        else if (WIFSIGNALED(status) && signalName(WTERMSIG(status)))
            snprintf(how, sizeof(how), "died of signal %d (%s)", WTERMSIG(status), signalName(WTERMSIG(status)));
        else if (WIFSIGNALED(status))
            snprintf(how, sizeof(how), "died of signal %d", WTERMSIG(status));
        else
            snprintf(how, sizeof(how), "exited with status %d", WEXITSTATUS(status));
        if (!c->gone) describeDeath(c, how);
        c->reaped = 1;
        return 0;
    }
}
#endif

/* await's question while the host waits for an answer. */
static int answering(void *context) {
    Channel *c = (Channel *)context;
    if (!running(c, 0)) return 0;
    if (c->timeout > 0 && nowNs() >= c->deadline) {
        char how[160];
        snprintf(how, sizeof(how), "did not answer within %g s (%s) and was killed", c->timeout, TIMEOUT_VARIABLE);
        describeDeath(c, how);
        killWorker(c);
        running(c, END_SECONDS);
        return 0;
    }
    return 1;
}

static int exchange(Channel *c, int function, Relay *relay, void *context, const char **death);

int channelCall(Channel *c, int function, Relay *relay, void *context, const char **death) {
    if (c->gone) {
        *death = c->death;
        return -1;
    }
    /* two threads in one instance would take each other's answers and wait for ever */
    if (__atomic_exchange_n(&c->busy, 1, __ATOMIC_ACQUIRE)) {
        relay(context, 3, "logStatusError", "refused: another call of this instance is under way on another thread; "
              "FMI allows one call at a time per instance");
        return 3;
    }
    int status = exchange(c, function, relay, context, death);
    __atomic_store_n(&c->busy, 0, __ATOMIC_RELEASE);
    return status;
}

/* channelCall's exchange of messages, the call's own alone. */
static int exchange(Channel *c, int function, Relay *relay, void *context, const char **death) {
    Shared *s = c->shared;
    s->function = function;
    s->kind = ASK_CALL;
    c->deadline = nowNs() + (uint64_t)(c->timeout * 1e9);
    for (;;) {
        uint32_t seen = load(&s->response);
        post(&s->request, &s->workerSleeps, workerEvent(c));
        if (!await(&s->response, seen, &s->hostSleeps, hostEvent(c), answering, c)) {
            *death = c->death;
            return -1;
        }
        /* the page is the worker's too, and a worker's bug may scribble on it: its texts are
           read only within their fields */
        s->category[sizeof(s->category) - 1] = s->text[sizeof(s->text) - 1] = '\0';
        int status = s->status < 0 || s->status > 4 ? 4 : s->status; /* an FMI status, fatal if not one */
        if (s->kind != ANSWER_LOG) return status;
        relay(context, status, s->category, s->text);
        s->kind = ASK_CONTINUE;
    }
}

void channelClose(Channel *c, int now) {
    if (!c) return;
    Shared *s = c->shared;
    if (!c->gone && !now) {
        s->kind = ASK_END;
        uint32_t seen = load(&s->response);
        c->timeout = END_SECONDS;
        c->deadline = nowNs() + (uint64_t)(END_SECONDS * 1e9);
        post(&s->request, &s->workerSleeps, workerEvent(c));
        await(&s->response, seen, &s->hostSleeps, hostEvent(c), answering, c);
    }
    if (running(c, now ? 0 : END_SECONDS)) {
        killWorker(c);
        running(c, END_SECONDS);
    }
#ifdef _WIN32
    UnmapViewOfFile(s);
    CloseHandle(c->mapping);
    CloseHandle(c->toWorker);
    CloseHandle(c->toHost);
    CloseHandle(c->process);
    CloseHandle(c->job);
#else
    munmap(s, CHANNEL_BYTES);
    close(c->lifeline);
#endif
    free(c);
}

int channelWanted(const char *resources, char *error, size_t size) {
    const char *value = getenv(SEPARATE_VARIABLE);
    if (value && *value) {
        if (!strcmp(value, "1") || !strcmp(value, "yes") || !strcmp(value, "true")) return 1;
        if (!strcmp(value, "0") || !strcmp(value, "no") || !strcmp(value, "false")) return 0;
        snprintf(error, size, "%s is '%.200s'; it must be 1 (each instance in a worker process of its own) or 0 (in "
                 "the host's process), or unset for the FMU's default", SEPARATE_VARIABLE, value);
        return -1;
    }
    char path[4096 + 64];
    snprintf(path, sizeof(path), "%sseparate-process.txt", resources);
    FILE *file = fopen(path, "rb");
    if (!file) return 0;
    int wanted = fgetc(file) == '1';
    fclose(file);
    return wanted;
}

double channelTimeout(char *error, size_t size) {
    const char *value = getenv(TIMEOUT_VARIABLE);
    if (!value || !*value) return 0;
    char *end;
    double seconds = strtod(value, &end);
    if (*end || !(seconds > 0) || seconds > 1e9) {
        snprintf(error, size, "%s is '%.200s'; it must be a number of seconds > 0 (the longest a call to a worker "
                 "process may take), or unset for no limit", TIMEOUT_VARIABLE, value);
        return -1;
    }
    return seconds;
}

/* What both platforms' channelOpen begin with: a channel of no worker yet; NULL and why. */
static Channel *newChannel(const char *library, double timeout, char *error, size_t size) {
    if (strlen(library) >= sizeof(((Shared *)0)->library)) {
        snprintf(error, size, "the path of the FMU's binary is longer than the %zu bytes a worker is handed",
                 sizeof(((Shared *)0)->library) - 1);
        return NULL;
    }
    Channel *c = (Channel *)calloc(1, sizeof(Channel));
    if (!c) {
        snprintf(error, size, "no memory for the channel to a worker process");
        return NULL;
    }
    c->timeout = timeout;
    return c;
}

#ifdef _WIN32
Channel *channelOpen(const char *worker, const char *library, double timeout, char *error, size_t size) {
    Channel *c = newChannel(library, timeout, error, size);
    if (!c) return NULL;
    SECURITY_ATTRIBUTES inherit = {sizeof(inherit), NULL, TRUE};
    c->mapping = CreateFileMappingW(INVALID_HANDLE_VALUE, &inherit, PAGE_READWRITE, 0, CHANNEL_BYTES, NULL);
    c->shared = c->mapping ? (Shared *)MapViewOfFile(c->mapping, FILE_MAP_ALL_ACCESS, 0, 0, CHANNEL_BYTES) : NULL;
    c->toWorker = CreateEventW(&inherit, FALSE, FALSE, NULL);
    c->toHost = CreateEventW(&inherit, FALSE, FALSE, NULL);
    HANDLE self = NULL;
    DuplicateHandle(GetCurrentProcess(), GetCurrentProcess(), GetCurrentProcess(), &self, SYNCHRONIZE, TRUE, 0);
    c->job = CreateJobObjectW(NULL, NULL);
    JOBOBJECT_EXTENDED_LIMIT_INFORMATION limits;
    memset(&limits, 0, sizeof(limits));
    limits.BasicLimitInformation.LimitFlags = JOB_OBJECT_LIMIT_KILL_ON_JOB_CLOSE;
    if (!c->shared || !c->toWorker || !c->toHost || !self || !c->job ||
        !SetInformationJobObject(c->job, JobObjectExtendedLimitInformation, &limits, sizeof(limits))) {
        snprintf(error, size, "cannot make the shared memory, events and job of a worker process (error %lu)",
                 (unsigned long)GetLastError());
        goto fail;
    }
    copyText(c->shared->library, sizeof(c->shared->library), library);
    wchar_t path[MAX_PATH], command[MAX_PATH + 128];
    if (!MultiByteToWideChar(CP_UTF8, 0, worker, -1, path, MAX_PATH)) {
        snprintf(error, size, "the path of %s is too long", worker);
        goto fail;
    }
    _snwprintf(command, MAX_PATH + 128, L"\"%ls\" %llu %llu %llu %llu", path,
               (unsigned long long)(uintptr_t)c->mapping, (unsigned long long)(uintptr_t)self,
               (unsigned long long)(uintptr_t)c->toWorker, (unsigned long long)(uintptr_t)c->toHost);
    command[MAX_PATH + 127] = L'\0';
    /* only these four handles are inherited, none of the host's others */
    HANDLE handed[4] = {c->mapping, self, c->toWorker, c->toHost};
    SIZE_T bytes = 0;
    InitializeProcThreadAttributeList(NULL, 1, 0, &bytes);
    LPPROC_THREAD_ATTRIBUTE_LIST attributes = (LPPROC_THREAD_ATTRIBUTE_LIST)malloc(bytes);
    STARTUPINFOEXW startup;
    memset(&startup, 0, sizeof(startup));
    startup.StartupInfo.cb = sizeof(startup);
    PROCESS_INFORMATION started;
    BOOL made = attributes && InitializeProcThreadAttributeList(attributes, 1, 0, &bytes) &&
                UpdateProcThreadAttribute(attributes, 0, PROC_THREAD_ATTRIBUTE_HANDLE_LIST, handed, sizeof(handed),
                                          NULL, NULL);
    startup.lpAttributeList = attributes;
    made = made && CreateProcessW(path, command, NULL, NULL, TRUE,
                                  CREATE_SUSPENDED | CREATE_NO_WINDOW | EXTENDED_STARTUPINFO_PRESENT, NULL, NULL,
                                  &startup.StartupInfo, &started);
    if (attributes) {
        DeleteProcThreadAttributeList(attributes);
        free(attributes);
    }
    CloseHandle(self);
    self = NULL;
    if (!made) {
        snprintf(error, size, "cannot start the worker process %s (error %lu)", worker, (unsigned long)GetLastError());
        goto fail;
    }
    AssignProcessToJobObject(c->job, started.hProcess);
    ResumeThread(started.hThread);
    CloseHandle(started.hThread);
    c->process = started.hProcess;
    c->pid = started.dwProcessId;
    return c;
fail:
    if (self) CloseHandle(self);
    if (c->shared) UnmapViewOfFile(c->shared);
    if (c->mapping) CloseHandle(c->mapping);
    if (c->toWorker) CloseHandle(c->toWorker);
    if (c->toHost) CloseHandle(c->toHost);
    if (c->job) CloseHandle(c->job);
    free(c);
    return NULL;
}
#else
/* ``fd`` moved to a number above 4 (close-on-exec), so that the child's dup2 onto 3 and 4
   cannot overwrite one source with the other. */
static int above(int fd) {
    if (fd > 4) return fd;
    int moved = fcntl(fd, F_DUPFD_CLOEXEC, 5);
    close(fd);
    return moved;
}

static void failure(char *error, size_t size, const char *what, const char *path, int number) {
    char reason[256];
    const char *text = strerror_r(number, reason, sizeof(reason));
    snprintf(error, size, "%s%s%s: %s", what, path ? " " : "", path ? path : "", text);
}

static int spawn(pid_t *pid, const char *worker, int shared, int lifeline) {
    posix_spawn_file_actions_t actions;
    posix_spawnattr_t attributes;
    posix_spawn_file_actions_init(&actions);
    posix_spawnattr_init(&attributes);
    posix_spawn_file_actions_adddup2(&actions, shared, 3);
    posix_spawn_file_actions_adddup2(&actions, lifeline, 4);
    /* a group of its own (the terminal's Ctrl-C is the host's to handle), no signal blocked, and
       what the host ignores or handles back at its default */
    sigset_t none, defaults;
    sigemptyset(&none);
    sigemptyset(&defaults);
    const int reset[] = {SIGPIPE, SIGCHLD, SIGINT, SIGQUIT, SIGTERM, SIGHUP, SIGUSR1, SIGUSR2, SIGALRM, SIGTTIN,
                         SIGTTOU, SIGSEGV, SIGABRT, SIGBUS, SIGFPE, SIGILL};
    for (size_t i = 0; i < sizeof(reset) / sizeof(reset[0]); i++) sigaddset(&defaults, reset[i]);
    posix_spawnattr_setflags(&attributes, POSIX_SPAWN_SETPGROUP | POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
    posix_spawnattr_setpgroup(&attributes, 0);
    posix_spawnattr_setsigmask(&attributes, &none);
    posix_spawnattr_setsigdefault(&attributes, &defaults);
    char *argv[] = {(char *)worker, NULL};
    int failed = posix_spawn(pid, worker, &actions, &attributes, argv, environ);
    posix_spawn_file_actions_destroy(&actions);
    posix_spawnattr_destroy(&attributes);
    return failed;
}

Channel *channelOpen(const char *worker, const char *library, double timeout, char *error, size_t size) {
    Channel *c = newChannel(library, timeout, error, size);
    if (!c) return NULL;
    c->lifeline = -1;
    int fd = (int)syscall(SYS_memfd_create, "gantry-crane-fmus-channel", 1u /* MFD_CLOEXEC */);
    if (fd < 0) { /* a kernel before 3.17: a file in /dev/shm, unlinked at once (its descriptor is handed on) */
        char name[] = "/dev/shm/gantry-crane-fmus-XXXXXX";
        fd = mkostemp(name, O_CLOEXEC);
        if (fd >= 0) unlink(name);
    }
    int life[2] = {-1, -1};
    if (fd < 0 || ftruncate(fd, CHANNEL_BYTES) != 0) {
        failure(error, size, "cannot make the shared memory of a worker process", NULL, errno);
        goto fail;
    }
    void *mapped = mmap(NULL, CHANNEL_BYTES, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    if (mapped == MAP_FAILED) {
        failure(error, size, "cannot map the shared memory of a worker process", NULL, errno);
        goto fail;
    }
    c->shared = (Shared *)mapped;
    copyText(c->shared->library, sizeof(c->shared->library), library);
    if (pipe2(life, O_CLOEXEC) != 0) {
        failure(error, size, "cannot make the lifeline of a worker process", NULL, errno);
        goto fail;
    }
    fd = above(fd);
    life[0] = above(life[0]);
    if (fd < 0 || life[0] < 0) {
        failure(error, size, "cannot hand the shared memory to a worker process", NULL, errno);
        goto fail;
    }
    int failed = spawn(&c->pid, worker, fd, life[0]);
    struct stat info;
    if (failed == EACCES && stat(worker, &info) == 0) {
        /* an importer that unzips without the files' modes (FMPy, Python's zipfile) leaves the worker
           not executable: it is this FMU's own file, in the folder the importer made for it (another
           thread's instance may have just done so: then only the start is tried again) */
        if (info.st_mode & S_IXUSR || chmod(worker, info.st_mode | ((info.st_mode & 0444) >> 2)) == 0)
            failed = spawn(&c->pid, worker, fd, life[0]);
    }
    if (failed) {
        failure(error, size, "cannot start the worker process", worker, failed);
        goto fail;
    }
    close(fd);
    close(life[0]);
    c->lifeline = life[1];
    return c;
fail:
    if (fd >= 0) close(fd);
    if (life[0] >= 0) close(life[0]);
    if (life[1] >= 0) close(life[1]);
    if (c->shared) munmap(c->shared, CHANNEL_BYTES);
    free(c);
    return NULL;
}
#endif

/* --- the worker's side --- */

static Shared *served;
static Handles handed;
static volatile int inCall;   /* a call is being served, on ``server`` */
#ifdef _WIN32
static DWORD server;
static int onServer(void) { return GetCurrentThreadId() == server; }

static DWORD WINAPI watch(LPVOID parameter) {
    (void)parameter;
    WaitForSingleObject((HANDLE)handed.lifeline, INFINITE);
    ExitProcess(0);
    return 0;
}
#else
static pthread_t server;
static int onServer(void) { return pthread_equal(pthread_self(), server); }

static void *watch(void *parameter) {
    (void)parameter;
    char byte;
    while (read((int)handed.lifeline, &byte, 1) < 0 && errno == EINTR) {}
    _exit(0); /* the host is gone */
    return NULL;
}
#endif

void channelLog(Shared *shared, int status, const char *category, const char *message) {
    if (!inCall || !onServer()) {
        fprintf(stderr, "worker %d: %s: %s\n", (int)shared->pid, category ? category : "", message ? message : "");
        return;
    }
    copyText(shared->category, sizeof(shared->category), category);
    copyText(shared->text, sizeof(shared->text), message);
    shared->status = status;
    shared->kind = ANSWER_LOG;
    uint32_t seen = load(&shared->request);
    post(&shared->response, &shared->hostSleeps, handed.toHost);
    await(&shared->request, seen, &shared->workerSleeps, handed.toWorker, NULL, NULL);
}

int channelServe(Shared *shared, const Handles *handles, Dispatch *dispatch, void *context) {
    served = shared;
    handed = *handles;
#ifdef _WIN32
    server = GetCurrentThreadId();
    shared->pid = (int32_t)GetCurrentProcessId();
    HANDLE watcher = CreateThread(NULL, 0, watch, NULL, 0, NULL);
    if (watcher) CloseHandle(watcher);
#else
    server = pthread_self();
    shared->pid = (int32_t)getpid();
    pthread_t watcher;
    if (pthread_create(&watcher, NULL, watch, NULL) == 0) pthread_detach(watcher);
#endif
    uint32_t seen = 0; /* the host's first call makes it 1 */
    for (;;) {
        await(&shared->request, seen, &shared->workerSleeps, handles->toWorker, NULL, NULL);
        int ending = shared->kind == ASK_END;
        if (!ending) {
            inCall = 1;
            shared->status = dispatch(shared, context);
            inCall = 0;
        }
        shared->kind = ANSWER_DONE;
        seen = load(&shared->request);
        post(&shared->response, &shared->hostSleeps, handles->toHost);
        if (ending) {
            fflush(NULL);
            return 0;
        }
    }
}
