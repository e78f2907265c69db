/*
 * crane-testbed: the testbed protocol (docs/testbed-protocol.md) in front of a crane, for the
 * rig's real-time computer. The crane is hardware.h's: simulated (hardware_sim.c) or the rig's.
 *
 * realtime clock: a control thread at 1 kHz reads the stop switch, watches the drive, reads the
 * encoders and writes the force; a network thread answers each command at once with the latest
 * measurement. lockstep clock (simulated crane only): the network thread advances the crane to
 * each command's time with its force held, as the simulated plant's sampled-data loop does.
 * The main thread waits for SIGTERM or SIGINT and logs what the other two count, so that neither
 * of them ever waits on stderr.
 */
#if defined(__linux__)
#define _GNU_SOURCE /* sched_setaffinity and CPU_SET, Linux's way to pin to a core */
#endif

#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <arpa/inet.h>
#include <netdb.h>
#include <netinet/in.h>
#include <sys/mman.h>
#include <sys/socket.h>

#include <openssl/crypto.h>
#include <openssl/err.h>

#include "hardware.h"
#include "keyfile.h"
#include "protocol.h"
#include "receiver.h"

#define NAME "crane-testbed-c"
#define PERIOD 0.001        /* [s] of the control loop: 1 kHz */
#define PERIOD_NS 1000000L  /* the same [ns] */
/* SCHED_FIFO priorities with --priority (docs/real-time.md): the control thread above the network
 * thread, so that no stream of datagrams, which keeps the network thread busy, can keep the 1 kHz
 * loop (the watchdog, the force) from running when both share a core; the main thread, which
 * only logs, stays in the normal class below both */
#define CONTROL_PRIORITY 50
#define NETWORK_PRIORITY 40
#define STACK_SIZE (1 << 20) /* per thread: with --lock-memory it is all locked */

/* the program's own options, in the shape of the backend's (hardware.h) so that one parser and
 * one help text take both */
static const struct hardware_option options[] = {
    {"--host", "HOST", "address to bind (default 127.0.0.1; off loopback only with --key)"},
    {"--port", "PORT", "UDP port (default 47800; 0: any, the line printed at start says which)"},
    {"--clock", "lockstep|realtime", "realtime (default), or lockstep: the crane moves to each command's time"},
    {"--key", "FILE", "the pre-shared key file (crane-testbed keygen FILE); none: the all-zero key, loopback only"},
    {"--peer", "HOST:PORT", "serve only datagrams from this address, a name resolved as --host is ([::1]:PORT for IPv6; default: any)"},
    {"--rig", "NAME", "the rig's name, which every WELCOME carries and a bridge may require (at most 32 bytes of UTF-8; default none)"},
    {"--watchdog", "S", "drive force zero after S seconds without a valid command (default 0.05)"},
    {"--force-limit", "N", "the most force the drive delivers [N] (default 1000)"},
    {"--travel", "MIN:MAX", "travel limits [m]: no force pushing the cart beyond them (default: none)"},
    {"--priority", NULL, "run the control thread in SCHED_FIFO at priority 50, the network thread at 40"},
    {"--cpu", "N", "pin the threads to core N"},
    {"--lock-memory", NULL, "lock the program's memory (mlockall)"},
    {"--help", NULL, "print this and exit"},
    {NULL, NULL, NULL}};

struct settings {
    const char *host, *port, *key_file, *peer, *rig;
    int lockstep, priority, lock_memory;
    long cpu; /* -1: not pinned */
    double watchdog, force_limit;
    int has_travel;
    double travel_min, travel_max;
};

struct measurement {
    double time; /* [s] on the testbed's clock */
    double x, theta, x_dot, theta_dot;
    int rates;
};

/* counted under the lock by the thread that sees the event */
struct counters {
    uint64_t repeated, watchdog_trips, clipped, travel_limit, emergency_stops;
};

static struct {
    struct settings settings;
    int socket;
    double start; /* [s] monotonic, the testbed clock's 0 */
    struct receiver receiver; /* the network thread's alone */
    uint64_t answered;        /* the network thread's alone; read after it ended */
    pthread_mutex_t lock;     /* of all that follows, shared by the threads */
    int stopping;
    int network_done;
    int armed;           /* the watchdog watches from the first valid command on */
    int tripped;         /* the watchdog tripped; cleared by the next command, which is told */
    int stop_pressed;
    double last_command; /* [s] monotonic */
    double trip_silence; /* [s] without a command at the last trip */
    double drive_force;  /* [N] the last command's force, clipped */
    struct measurement latest;
    double clock;                  /* lockstep [s] */
    int measured;                  /* lockstep: answer was measured at clock */
    struct protocol_state answer;  /* lockstep: the last answer, for a retry */
    struct protocol_command first_clipped;
    struct counters counters;
} testbed = {.lock = PTHREAD_MUTEX_INITIALIZER};

static volatile sig_atomic_t woken; /* set in the network thread by SIGUSR1: stop */

static void wake(int signal_number) {
    (void)signal_number;
    woken = 1;
}

static double monotonic(void) {
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + (double)now.tv_nsec * 1e-9;
}

#if defined(__GNUC__)
#define PRINTF_LIKE __attribute__((format(printf, 1, 2)))
#define NO_RETURN __attribute__((noreturn))
#else
#define PRINTF_LIKE
#define NO_RETURN
#endif

static void say(const char *format, va_list arguments) {
    fputs(NAME ": ", stderr);
    vfprintf(stderr, format, arguments);
    fputc('\n', stderr);
    fflush(stderr);
}

static void warn(const char *format, ...) PRINTF_LIKE;
static void warn(const char *format, ...) {
    va_list arguments;
    va_start(arguments, format);
    say(format, arguments);
    va_end(arguments);
}

/* What the network and control threads (and the crane's backend) have to say: a bounded queue
 * that the main thread writes to stderr, so that no thread but main ever waits on it (a blocked
 * terminal, a full pipe). A message that finds it full is dropped and counted. */
#define NOTES 64
#define NOTE_SIZE 512
static struct {
    pthread_mutex_t lock; /* held only to copy a message in or out */
    char text[NOTES][NOTE_SIZE];
    unsigned first, count;
    uint64_t dropped;
} notes = {.lock = PTHREAD_MUTEX_INITIALIZER};

void testbed_note(const char *format, ...) {
    char text[NOTE_SIZE];
    va_list arguments;
    va_start(arguments, format);
    vsnprintf(text, sizeof text, format, arguments);
    va_end(arguments);
    pthread_mutex_lock(&notes.lock);
    if (notes.count == NOTES) {
        notes.dropped++;
    } else {
        memcpy(notes.text[(notes.first + notes.count) % NOTES], text, sizeof text);
        notes.count++;
    }
    pthread_mutex_unlock(&notes.lock);
}

static void note_line(const char *line) { testbed_note("%s", line); }

/* main: writes what is queued, and how many messages the queue dropped since the last look */
static void write_notes(void) {
    static char text[NOTES][NOTE_SIZE];
    static uint64_t said_dropped;
    unsigned count;
    uint64_t dropped;
    pthread_mutex_lock(&notes.lock);
    count = notes.count;
    for (unsigned i = 0; i < count; i++) memcpy(text[i], notes.text[(notes.first + i) % NOTES], NOTE_SIZE);
    notes.first = (notes.first + count) % NOTES;
    notes.count = 0;
    dropped = notes.dropped;
    pthread_mutex_unlock(&notes.lock);
    for (unsigned i = 0; i < count; i++) warn("%s", text[i]);
    if (dropped > said_dropped) {
        warn("%" PRIu64 " messages of the threads were dropped: their queue of %d was full (%" PRIu64 " in all)",
             dropped - said_dropped, NOTES, dropped);
        said_dropped = dropped;
    }
}

/* a refused option or value: exit status 2 */
static void refuse(const char *format, ...) PRINTF_LIKE NO_RETURN;
static void refuse(const char *format, ...) {
    va_list arguments;
    va_start(arguments, format);
    say(format, arguments);
    va_end(arguments);
    exit(2);
}

/* a failure to start: exit status 1 */
static void fail(const char *format, ...) PRINTF_LIKE NO_RETURN;
static void fail(const char *format, ...) {
    va_list arguments;
    va_start(arguments, format);
    say(format, arguments);
    va_end(arguments);
    exit(1);
}

/* a finite number, all of text */
static int number(const char *text, double *value) {
    char *end;
    if (!*text || strchr(" \t\n\v\f\r", *text)) return 0;
    *value = strtod(text, &end);
    return !*end && isfinite(*value);
}

/* an integer in [low, high], all of text */
static int integer(const char *text, long low, long high, long *value) {
    char *end;
    if (!*text || strchr(" \t\n\v\f\r+", *text)) return 0;
    errno = 0;
    *value = strtol(text, &end, 10);
    return !*end && errno == 0 && *value >= low && *value <= high;
}

static const struct hardware_option *find(const struct hardware_option *table, const char *name) {
    for (; table->name; table++)
        if (strcmp(table->name, name) == 0) return table;
    return NULL;
}

static void help(void) {
    const struct hardware_option *tables[] = {options, hardware_options};
    printf("usage: crane-testbed [OPTION VALUE]... (testbed/c/README.md)\n"
           "Serve the testbed protocol, version 2, in front of %s crane.\n",
           hardware_is_simulated ? "a simulated" : "the rig's");
    for (int t = 0; t < 2; t++) {
        printf("\n%s:\n", t ? (hardware_is_simulated ? "the simulated crane" : "the rig") : "options");
        for (const struct hardware_option *o = tables[t]; o->name; o++) {
            char left[64];
            snprintf(left, sizeof left, "%s%s%s", o->name, o->value ? " " : "", o->value ? o->value : "");
            printf("  %-28s %s\n", left, o->help);
        }
    }
    exit(0);
}

static void parse(int argc, char **argv, struct settings *s) {
    char error[512];
    *s = (struct settings){"127.0.0.1", "47800", NULL, NULL, "", 0, 0, 0, -1, 0.05, 1000.0, 0, 0.0, 0.0};
    for (int i = 1; i < argc; i++) {
        const char *name = argv[i], *value = NULL;
        const struct hardware_option *own = find(options, name), *option = own ? own : find(hardware_options, name);
        long n;
        if (!option) refuse("%s: unknown option (--help lists them)", name);
        if (option->value) {
            if (i + 1 == argc) refuse("%s needs a value: %s", name, option->value);
            value = argv[++i];
        }
        if (!own) {
            if (hardware_set_option(name, value, error, sizeof error) != 0) refuse("%s", error);
        } else if (strcmp(name, "--help") == 0) {
            help();
        } else if (strcmp(name, "--host") == 0) {
            if (!*value) refuse("--host '': expected an address of this machine");
            s->host = value;
        } else if (strcmp(name, "--port") == 0) {
            if (!integer(value, 0, 65535, &n)) refuse("--port '%s': expected an integer in [0, 65535]", value);
            s->port = value;
        } else if (strcmp(name, "--clock") == 0) {
            if (strcmp(value, "lockstep") && strcmp(value, "realtime"))
                refuse("--clock '%s': expected lockstep or realtime", value);
            s->lockstep = strcmp(value, "lockstep") == 0;
        } else if (strcmp(name, "--key") == 0) {
            s->key_file = value;
        } else if (strcmp(name, "--rig") == 0) {
            if (!protocol_rig_fits(value))
                refuse("--rig '%s': a rig's name is at most %d bytes of UTF-8", value, PROTOCOL_RIG_SIZE);
            s->rig = value;
        } else if (strcmp(name, "--peer") == 0) {
            const char *colon = strrchr(value, ':');
            if (!colon || colon == value || !integer(colon + 1, 0, 65535, &n))
                refuse("--peer '%s': expected HOST:PORT with PORT in [0, 65535]", value);
            s->peer = value;
        } else if (strcmp(name, "--watchdog") == 0) {
            if (!number(value, &s->watchdog) || !(s->watchdog > 0.0))
                refuse("--watchdog '%s': expected a time > 0 [s]", value);
        } else if (strcmp(name, "--force-limit") == 0) {
            if (!number(value, &s->force_limit) || !(s->force_limit > 0.0))
                refuse("--force-limit '%s': expected a force > 0 [N]", value);
        } else if (strcmp(name, "--travel") == 0) {
            char low[64];
            const char *colon = strchr(value, ':');
            const size_t length = colon ? (size_t)(colon - value) : 0;
            if (colon && length < sizeof low) {
                memcpy(low, value, length);
                low[length] = '\0';
            }
            if (!colon || length >= sizeof low || !number(low, &s->travel_min) ||
                !number(colon + 1, &s->travel_max) || !(s->travel_min < s->travel_max))
                refuse("--travel '%s': expected MIN:MAX [m], two numbers with MIN < MAX", value);
            s->has_travel = 1;
        } else if (strcmp(name, "--priority") == 0) {
            s->priority = 1;
        } else if (strcmp(name, "--cpu") == 0) {
            if (!integer(value, 0, 1 << 20, &s->cpu)) refuse("--cpu '%s': expected the number of a core", value);
        } else if (strcmp(name, "--lock-memory") == 0) {
            s->lock_memory = 1;
        }
    }
}

static int is_loopback(const struct sockaddr *address) {
    if (address->sa_family == AF_INET) {
        struct sockaddr_in a;
        memcpy(&a, address, sizeof a);
        return (ntohl(a.sin_addr.s_addr) >> 24) == 127;
    }
    if (address->sa_family == AF_INET6) {
        struct sockaddr_in6 a;
        memcpy(&a, address, sizeof a);
        return IN6_IS_ADDR_LOOPBACK(&a.sin6_addr);
    }
    return 0;
}

/* the peer's address, in the family of the socket's */
static socklen_t resolve_peer(const char *given, int family, struct sockaddr_storage *peer) {
    char host[256];
    const char *text = given;
    const char *colon = strrchr(text, ':');
    size_t length = (size_t)(colon - text);
    struct addrinfo hints, *found;
    int status;
    if (text[0] == '[' && length >= 2 && text[length - 1] == ']') { /* [::1]:PORT */
        text++;
        length -= 2;
    }
    if (length >= sizeof host) refuse("--peer '%s': the host name is too long", given);
    memcpy(host, text, length);
    host[length] = '\0';
    memset(&hints, 0, sizeof hints);
    hints.ai_family = family;
    hints.ai_socktype = SOCK_DGRAM;
    hints.ai_flags = AI_NUMERICSERV;
    status = getaddrinfo(host, colon + 1, &hints, &found);
    if (status != 0)
        refuse("--peer '%s': %s is not an address of the family of --host %s: %s", given, host,
               testbed.settings.host, gai_strerror(status));
    memcpy(peer, found->ai_addr, found->ai_addrlen);
    length = found->ai_addrlen;
    freeaddrinfo(found);
    return (socklen_t)length;
}

/* --cpu, --lock-memory: before the threads start, which inherit them; a refusal is a warning that
 * names the missing right, and the run goes on (--priority is each thread's: start_thread) */
static void prepare_process(const struct settings *s) {
    if (s->cpu >= 0) {
#if defined(__linux__)
        cpu_set_t cores;
        CPU_ZERO(&cores);
        CPU_SET((int)s->cpu, &cores);
        if (sched_setaffinity(0, sizeof cores, &cores) != 0)
            warn("--cpu: pinning to core %ld was refused (%s); it needs a core of this process's cpuset; the run goes "
                 "on unpinned", s->cpu, strerror(errno));
#else
        warn("--cpu: this operating system does not let a process choose its core; the run goes on unpinned");
#endif
    }
    if (s->lock_memory && mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
        warn("--lock-memory: mlockall was refused (%s); it needs root, CAP_IPC_LOCK or a memlock limit above the "
             "process's size (ulimit -l); the run goes on with pageable memory", strerror(errno));
}

static void check_cpu(long cpu) {
#if defined(__linux__)
    cpu_set_t allowed;
    char list[512] = "";
    if (cpu < 0 || sched_getaffinity(0, sizeof allowed, &allowed) != 0) return;
    if (cpu < CPU_SETSIZE && CPU_ISSET((int)cpu, &allowed)) return;
    for (int i = 0; i < CPU_SETSIZE; i++)
        if (CPU_ISSET(i, &allowed) && strlen(list) + 16 < sizeof list)
            snprintf(list + strlen(list), sizeof list - strlen(list), "%s%d", *list ? ", " : "", i);
    refuse("--cpu '%ld': this process may run on cores %s; choose one of them", cpu, list);
#else
    (void)cpu;
#endif
}

/* whether the drive refuses force F [N] at x [m]: it would push the cart beyond its travel */
static int beyond_travel(double x, double F) {
    const struct settings *s = &testbed.settings;
    return s->has_travel && ((x <= s->travel_min && F < 0.0) || (x >= s->travel_max && F > 0.0));
}

/* the force the drive delivers for a command [N]: at most force_limit */
static double drive(const struct protocol_command *command) {
    const double limit = testbed.settings.force_limit;
    if (fabs(command->F_a) <= limit) return command->F_a;
    if (++testbed.counters.clipped == 1) testbed.first_clipped = *command;
    return copysign(limit, command->F_a);
}

/* the flags of the drive for a command's force F at x, counting a travel limit */
static uint32_t drive_flags(double x, double F) {
    uint32_t flags = testbed.stop_pressed ? PROTOCOL_EMERGENCY_STOP : 0;
    if (beyond_travel(x, F)) {
        flags |= PROTOCOL_TRAVEL_LIMIT;
        testbed.counters.travel_limit++;
    }
    return flags;
}

/* The stop switch, under the lock. Its release does not resume the force commanded before it: the
 * drive stays at zero until a command arrives after the release (a reset). */
static void press(int pressed) {
    if (pressed && !testbed.stop_pressed) testbed.counters.emergency_stops++;
    if (!pressed && testbed.stop_pressed) testbed.drive_force = 0.0;
    testbed.stop_pressed = pressed;
}

/* lockstep, under the lock: advance the crane to the command's time, its force held, and measure */
static void act_lockstep(const struct protocol_command *command, struct protocol_state *answer) {
    /* the drive takes every command, a retry too (so testbed/emulator.py counts clipped) */
    const double F = drive(command);
    double x, theta, x_dot, theta_dot;
    uint32_t flags;
    int rates;
    if (!(command->time > testbed.clock) && testbed.measured) { /* the bridge's retry of a lost answer */
        testbed.counters.repeated++;
        *answer = testbed.answer;
        answer->sequence = command->sequence;
        return;
    }
    press(hardware_read_stop_switch());
    hardware_read_encoders(&x, &theta, &x_dot, &theta_dot);
    flags = drive_flags(x, F);
    hardware_write_force(flags & (PROTOCOL_EMERGENCY_STOP | PROTOCOL_TRAVEL_LIMIT) ? 0.0 : F);
    if (command->time > testbed.clock) {
        hardware_advance(command->time - testbed.clock);
        testbed.clock = command->time;
    }
    rates = hardware_read_encoders(&x, &theta, &x_dot, &theta_dot);
    *answer = (struct protocol_state){command->sequence, testbed.clock, x, theta, x_dot, theta_dot,
                                      flags | (rates ? PROTOCOL_RATES_VALID : 0)};
    testbed.answer = *answer;
    testbed.measured = 1;
}

/* realtime, under the lock: the force for the control thread, the latest measurement as answer */
static void act_realtime(const struct protocol_command *command, struct protocol_state *answer) {
    const struct measurement *m = &testbed.latest;
    const double F = testbed.drive_force = drive(command);
    uint32_t flags = drive_flags(m->x, F) | (m->rates ? PROTOCOL_RATES_VALID : 0);
    if (testbed.tripped) { /* told once, then the drive is enabled again */
        flags |= PROTOCOL_WATCHDOG;
        testbed.tripped = 0;
    }
    *answer = (struct protocol_state){command->sequence, m->time, m->x, m->theta, m->x_dot, m->theta_dot, flags};
}

static void send_to(const uint8_t *data, size_t size, const struct sockaddr *to, socklen_t to_size) {
    static int failed; /* the network thread's; only the first failure is logged */
    if (sendto(testbed.socket, data, size, 0, to, to_size) == (ssize_t)size) {
        if (size == PROTOCOL_STATE_SIZE) testbed.answered++;
    } else if (!failed) {
        char text[96];
        failed = 1;
        receiver_address_text(to, to_size, text, sizeof text);
        testbed_note("cannot answer %s: %s (only the first failure is logged)", text, strerror(errno));
    }
}

static void *network(void *unused) {
    sigset_t signals;
    int mac_failed = 0;
    (void)unused;
    sigemptyset(&signals);
    sigaddset(&signals, SIGUSR1);
    pthread_sigmask(SIG_UNBLOCK, &signals, NULL);
    while (!woken) {
        uint8_t data[2048], state[PROTOCOL_STATE_SIZE];
        struct sockaddr_storage from;
        socklen_t from_size = sizeof from;
        struct receiver_result result;
        struct protocol_state answer;
        const ssize_t size = recvfrom(testbed.socket, data, sizeof data, 0, (struct sockaddr *)&from, &from_size);
        if (size < 0 || woken) continue; /* EINTR, or the ICMP error of an earlier answer: keep serving */
        switch (receiver_receive(&testbed.receiver, data, (size_t)size, (struct sockaddr *)&from, from_size, monotonic(),
                                 &result)) {
        case RECEIVER_WELCOME:
            send_to(result.welcome, sizeof result.welcome, (struct sockaddr *)&from, from_size);
            break;
        case RECEIVER_COMMAND:
            pthread_mutex_lock(&testbed.lock);
            if (testbed.stopping) { /* the force is zero for good: no command acts any more */
                pthread_mutex_unlock(&testbed.lock);
                break;
            }
            testbed.last_command = monotonic();
            testbed.armed = 1;
            if (testbed.settings.lockstep)
                act_lockstep(&result.command, &answer);
            else
                act_realtime(&result.command, &answer);
            pthread_mutex_unlock(&testbed.lock);
            if (protocol_encode_state(result.session_key, result.session, &answer, state)) {
                send_to(state, sizeof state, (struct sockaddr *)&from, from_size);
            } else if (!mac_failed) { /* the command is acted on, its answer cannot be sealed: not sent */
                mac_failed = 1;
                testbed_note("libcrypto failed to MAC the answer to command %" PRIu64 ": not sent (only the first "
                             "failure is logged)", result.command.sequence);
            }
            break;
        case RECEIVER_NOTHING:
            break;
        }
    }
    pthread_mutex_lock(&testbed.lock);
    testbed.network_done = 1;
    pthread_mutex_unlock(&testbed.lock);
    return NULL;
}

/* one tick of the control loop; 0 when the program stops */
static int tick(void) {
    const int pressed = hardware_read_stop_switch();
    const double now = monotonic();
    struct measurement m;
    double F;
    pthread_mutex_lock(&testbed.lock);
    if (testbed.stopping) {
        pthread_mutex_unlock(&testbed.lock);
        hardware_write_force(0.0); /* the control thread's last call, before any thread is stopped */
        return 0;
    }
    press(pressed);
    if (testbed.armed && !testbed.tripped && now - testbed.last_command > testbed.settings.watchdog) {
        testbed.tripped = 1;
        testbed.drive_force = 0.0;
        testbed.counters.watchdog_trips++;
        testbed.trip_silence = now - testbed.last_command;
    }
    pthread_mutex_unlock(&testbed.lock);
    hardware_advance(PERIOD);
    m.rates = hardware_read_encoders(&m.x, &m.theta, &m.x_dot, &m.theta_dot);
    m.time = monotonic() - testbed.start;
    pthread_mutex_lock(&testbed.lock);
    testbed.latest = m;
    /* the travel limit is the drive's at every tick, not only at a command: the cart moves on */
    F = testbed.tripped || testbed.stop_pressed || beyond_travel(m.x, testbed.drive_force) ? 0.0 : testbed.drive_force;
    pthread_mutex_unlock(&testbed.lock);
    hardware_write_force(F);
    return 1;
}

static void add_period(struct timespec *t) {
    t->tv_nsec += PERIOD_NS;
    if (t->tv_nsec >= 1000000000L) {
        t->tv_nsec -= 1000000000L;
        t->tv_sec++;
    }
}

static void *control(void *unused) {
    struct timespec next, now;
    (void)unused;
    clock_gettime(CLOCK_MONOTONIC, &next);
    add_period(&next);
    for (;;) {
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL) == EINTR) {}
        if (!tick()) return NULL;
        add_period(&next);
        clock_gettime(CLOCK_MONOTONIC, &now);
        if (next.tv_sec < now.tv_sec || (next.tv_sec == now.tv_sec && next.tv_nsec <= now.tv_nsec)) {
            next = now; /* fell behind: the next tick a period from now, no burst of catching up */
            add_period(&next);
        }
    }
}

/* what the threads counted since the last look, logged from the main thread */
static void report(struct counters *logged) {
    struct counters c;
    struct protocol_command clipped;
    double silence;
    pthread_mutex_lock(&testbed.lock);
    c = testbed.counters;
    clipped = testbed.first_clipped;
    silence = testbed.trip_silence;
    pthread_mutex_unlock(&testbed.lock);
    if (c.clipped && !logged->clipped)
        warn("command %" PRIu64 " asks for F_a = %g N; the drive delivers at most %g N (counted as clipped; only the "
             "first is logged)", clipped.sequence, clipped.F_a, testbed.settings.force_limit);
    if (c.travel_limit && !logged->travel_limit)
        warn("a command asked for force beyond the travel limits (--travel %g:%g): drive force zero (counted as "
             "travel_limit; only the first is logged)", testbed.settings.travel_min, testbed.settings.travel_max);
    if (c.watchdog_trips > logged->watchdog_trips) /* one line per look; several trips in one are said so */
        warn("watchdog: no valid command for %.1f ms (limit %.0f ms), drive force set to zero (trip %" PRIu64 ")",
             1000.0 * silence, 1000.0 * testbed.settings.watchdog, c.watchdog_trips);
    if (c.emergency_stops > logged->emergency_stops)
        warn("emergency stop pressed: drive force zero while it is (press %" PRIu64 ")", c.emergency_stops);
    *logged = c;
}

/* A thread of the program; with --priority in SCHED_FIFO at ``priority``, and if that is refused at
 * normal priority, with a warning that names the missing right (once: both threads need the same). */
static void start_thread(pthread_t *thread, void *(*run)(void *), int priority) {
    static int refused;
    pthread_attr_t attributes;
    int status = EPERM;
    if (testbed.settings.priority && !refused) {
        struct sched_param parameter;
        memset(&parameter, 0, sizeof parameter);
        parameter.sched_priority = priority;
        pthread_attr_init(&attributes);
        pthread_attr_setstacksize(&attributes, STACK_SIZE);
        pthread_attr_setinheritsched(&attributes, PTHREAD_EXPLICIT_SCHED);
        pthread_attr_setschedpolicy(&attributes, SCHED_FIFO);
        pthread_attr_setschedparam(&attributes, &parameter);
        status = pthread_create(thread, &attributes, run, NULL);
        pthread_attr_destroy(&attributes);
        if (status == EPERM || status == EINVAL) {
            refused = 1;
            warn("--priority: the real-time scheduling class SCHED_FIFO was refused (%s); it needs root, CAP_SYS_NICE "
                 "or an rtprio limit (ulimit -r, /etc/security/limits.conf); the run goes on at normal priority",
                 strerror(status));
        }
    }
    if (!testbed.settings.priority || refused) {
        pthread_attr_init(&attributes);
        pthread_attr_setstacksize(&attributes, STACK_SIZE);
        status = pthread_create(thread, &attributes, run, NULL);
        pthread_attr_destroy(&attributes);
    }
    if (status != 0) fail("cannot start a thread: %s", strerror(status));
}

int main(int argc, char **argv) {
    struct settings *s = &testbed.settings;
    uint8_t key[PROTOCOL_KEY_SIZE] = {0};
    char error[512], address_text[96];
    struct addrinfo hints, *bound;
    struct sockaddr_storage peer, local;
    socklen_t peer_size = 0, local_size = sizeof local;
    struct sigaction action;
    sigset_t signals;
    pthread_t network_thread, control_thread;
    struct counters logged = {0};
    int status, done = 0;

    parse(argc, argv, s);
    if (s->lockstep && !hardware_is_simulated)
        refuse("--clock lockstep: only the simulated crane has a lockstep clock; a real crane moves by itself, use "
               "--clock realtime");
    if (s->key_file && keyfile_load(s->key_file, key, error, sizeof error) != 0) {
        OPENSSL_cleanse(key, sizeof key);
        refuse("--key: %s", error);
    }
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_DGRAM;
    hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
    status = getaddrinfo(s->host, s->port, &hints, &bound);
    if (status != 0) refuse("--host '%s': cannot be resolved: %s", s->host, gai_strerror(status));
    if (!s->key_file && !is_loopback(bound->ai_addr)) {
        char host[64] = "?";
        getnameinfo(bound->ai_addr, bound->ai_addrlen, host, sizeof host, NULL, 0, NI_NUMERICHOST);
        refuse("--host: the testbed does not listen on %s without a key: it is not a loopback address, and anyone on "
               "the network could command the crane. Make a key file with `crane-testbed keygen FILE`, copy it to both "
               "ends and name it (docs/testbed-protocol.md, \"Keys\")", host);
    }
    if (s->peer) peer_size = resolve_peer(s->peer, bound->ai_family, &peer);
    if (!receiver_init(&testbed.receiver, key, s->peer ? (struct sockaddr *)&peer : NULL, peer_size, s->rig,
                       note_line)) {
        char reason[256] = "no error reported";
        if (ERR_peek_last_error()) ERR_error_string_n(ERR_peek_last_error(), reason, sizeof reason);
        fail("libcrypto cannot prepare HMAC-SHA256 with the key (%s): the testbed needs OpenSSL 3's default "
             "provider", reason);
    }
    OPENSSL_cleanse(key, sizeof key); /* the receiver has its own copy */
    /* in real time a command older than the drive's watchdog period is not acted on */
    testbed.receiver.late_after = s->lockstep ? 0.0 : s->watchdog;
    check_cpu(s->cpu);
    if (hardware_open(error, sizeof error) != 0) fail("cannot open the crane: %s", error);

    testbed.socket = socket(bound->ai_family, SOCK_DGRAM, 0);
    if (testbed.socket < 0 || bind(testbed.socket, bound->ai_addr, bound->ai_addrlen) != 0)
        fail("cannot listen on %s:%s: %s; %s", s->host, s->port, strerror(errno),
             errno == EADDRINUSE ? "is another testbed running there? Stop it, or choose another --port"
                                 : "--host must be an address of this machine");
    freeaddrinfo(bound);
    getsockname(testbed.socket, (struct sockaddr *)&local, &local_size);
    receiver_address_text((struct sockaddr *)&local, local_size, address_text, sizeof address_text);

    prepare_process(s);
    /* SIGTERM and SIGINT for the main thread's sigtimedwait, SIGUSR1 for the network thread's
     * wake-up: blocked here, so in every thread that does not unblock them */
    memset(&action, 0, sizeof action);
    action.sa_handler = wake; /* no SA_RESTART: recvfrom returns */
    sigemptyset(&action.sa_mask);
    sigaction(SIGUSR1, &action, NULL);
    sigemptyset(&signals);
    sigaddset(&signals, SIGTERM);
    sigaddset(&signals, SIGINT);
    sigaddset(&signals, SIGUSR1);
    pthread_sigmask(SIG_BLOCK, &signals, NULL);

    hardware_write_force(0.0);
    testbed.latest.rates = hardware_read_encoders(&testbed.latest.x, &testbed.latest.theta, &testbed.latest.x_dot,
                                                  &testbed.latest.theta_dot);
    testbed.start = monotonic();
    if (!s->lockstep) start_thread(&control_thread, control, CONTROL_PRIORITY);
    start_thread(&network_thread, network, NETWORK_PRIORITY);
    printf(NAME ": %s testbed listening on %s\n", s->lockstep ? "lockstep" : "realtime", address_text);
    fflush(stdout);

    sigdelset(&signals, SIGUSR1);
    for (;;) {
        const struct timespec look = {0, 100000000L}; /* how often the threads' counts are logged */
        const int received = sigtimedwait(&signals, NULL, &look);
        write_notes();
        report(&logged);
        if (received == SIGTERM || received == SIGINT) break;
    }
    /* zero force first: the control thread writes it at its next tick and ends (joined at once); in
     * lockstep, the network thread writes forces only under the lock, so main writes it there */
    pthread_mutex_lock(&testbed.lock);
    testbed.stopping = 1;
    testbed.drive_force = 0.0;
    if (s->lockstep) hardware_write_force(0.0);
    pthread_mutex_unlock(&testbed.lock);
    if (!s->lockstep) pthread_join(control_thread, NULL);
    while (!done) { /* again and again: a signal just before recvfrom would not interrupt it */
        const struct timespec pause = {0, 10000000L};
        pthread_kill(network_thread, SIGUSR1);
        nanosleep(&pause, NULL);
        pthread_mutex_lock(&testbed.lock);
        done = testbed.network_done;
        pthread_mutex_unlock(&testbed.lock);
    }
    pthread_join(network_thread, NULL);
    hardware_write_force(0.0);
    hardware_close();
    receiver_free(&testbed.receiver);
    write_notes();
    report(&logged);
    {
        const struct receiver *r = &testbed.receiver;
        const struct counters *c = &testbed.counters;
        printf(NAME ": stopped; {\"answered\": %" PRIu64 ", \"repeated\": %" PRIu64 ", \"handshakes\": %" PRIu64
               ", \"ended\": %" PRIu64
               ", \"malformed\": %" PRIu64 ", \"old_version\": %" PRIu64 ", \"foreign\": %" PRIu64
               ", \"other_session\": %" PRIu64 ", \"bad_mac\": %" PRIu64 ", \"stale\": %" PRIu64
               ", \"late\": %" PRIu64
               ", \"watchdog_trips\": %" PRIu64 ", \"clipped\": %" PRIu64 ", \"travel_limit\": %" PRIu64
               ", \"emergency_stops\": %" PRIu64 "}\n",
               testbed.answered, c->repeated, r->handshakes, r->ended, r->dropped[PROTOCOL_MALFORMED],
               r->dropped[PROTOCOL_OLD_VERSION], r->dropped[PROTOCOL_FOREIGN], r->dropped[PROTOCOL_OTHER_SESSION],
               r->dropped[PROTOCOL_BAD_MAC], r->dropped[PROTOCOL_STALE], r->dropped[PROTOCOL_LATE], c->watchdog_trips,
               c->clipped,
               c->travel_limit, c->emergency_stops);
    }
    fflush(stdout);
    return 0;
}
