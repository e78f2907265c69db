/*
 * testbed-selftest: the protocol and the receiver checked in process, no socket.
 *   example       the worked example of docs/testbed-protocol.md, encoded and decoded back
 *   fuzz N SEED   N random and N mutated datagrams into a receiver: none may be acted on
 *   sessions N    N handshakes into one receiver: each session's key replaces the one before
 *   bench N       the cost of sealing and verifying, and of dropping a forgery [ns/datagram]
 */
#include <inttypes.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <netinet/in.h>

#include "hardware.h"
#include "protocol.h"
#include "receiver.h"

/* the simulated crane's count of advances its drive ran at zero force (hardware_sim.c) */
unsigned long long hardware_sim_drive_timeouts(void);

#define SESSION 0x12345678u /* the worked example's */
#define EXAMPLE_PATIENCE 0.2  /* [s] the worked example's bridge: 4 attempts of 50 ms */
#define EXAMPLE_RIG "lab rig 1"

static int failures;

static void expect(int ok, const char *what) {
    if (!ok) {
        fprintf(stderr, "testbed-selftest: FAILED: %s\n", what);
        failures++;
    }
}

static void print_hex(const char *name, const uint8_t *data, size_t size) {
    printf("%-14s", name);
    for (size_t i = 0; i < size; i++) printf("%02x", data[i]);
    putchar('\n');
}

/* the sender of every datagram fed in: the address does not matter without a peer */
static struct sockaddr_in sender(void) {
    struct sockaddr_in address;
    memset(&address, 0, sizeof address);
    address.sin_family = AF_INET;
    address.sin_port = htons(40000);
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    return address;
}

/* the worked example's "random" numbers: the session 0x12345678 (little-endian), then N_t */
static int example_random(unsigned char *buffer, int size) {
    static const uint8_t drawn[] = {0x78, 0x56, 0x34, 0x12, 0x70, 0x71, 0x72, 0x73, 0x74, 0x75, 0x76, 0x77,
                                    0x78, 0x79, 0x7a, 0x7b, 0x7c, 0x7d, 0x7e, 0x7f};
    static size_t used;
    if (size < 0 || used + (size_t)size > sizeof drawn) return 0;
    memcpy(buffer, drawn + used, (size_t)size);
    used += (size_t)size;
    return 1;
}

/* The testbed's side runs through a receiver (its WELCOME must be the doc's byte for byte), the
 * bridge's through the protocol's decoders. */
static int example(void) {
    uint8_t key_bytes[PROTOCOL_KEY_SIZE], bridge_nonce[PROTOCOL_NONCE_SIZE], testbed_nonce[PROTOCOL_NONCE_SIZE];
    uint8_t hello[PROTOCOL_HELLO_SIZE], command[PROTOCOL_COMMAND_SIZE], state[PROTOCOL_STATE_SIZE];
    uint8_t session_bytes[PROTOCOL_KEY_SIZE], nonce_back[PROTOCOL_NONCE_SIZE], testbed_back[PROTOCOL_NONCE_SIZE];
    struct protocol_key key, session_key = {{0}, NULL};
    static struct receiver receiver;
    struct receiver_result result;
    const struct sockaddr_in from = sender();
    const struct protocol_command sent = {1, 0.005, 2.5, 0.01};
    const struct protocol_state answered = {1, 0.005, 0.0001, -0.0017453292519943296, 0.0, 0.0, 0};
    struct protocol_state state_back;
    uint32_t session = 0;
    double patience = 0.0, idle = 0.0, clock = -1.0;
    char rig[PROTOCOL_RIG_SIZE + 1];
    for (int i = 0; i < PROTOCOL_KEY_SIZE; i++) key_bytes[i] = (uint8_t)i;
    for (int i = 0; i < PROTOCOL_NONCE_SIZE; i++) {
        bridge_nonce[i] = (uint8_t)(0xb0 + i);
        testbed_nonce[i] = (uint8_t)(0x70 + i);
    }
    if (!protocol_key_init(&key, key_bytes) ||
        !receiver_init(&receiver, key_bytes, NULL, 0, EXAMPLE_RIG, NULL)) { /* silent: the stale drop below is expected */
        fprintf(stderr, "testbed-selftest: FAILED: libcrypto cannot prepare HMAC-SHA256\n");
        protocol_key_free(&key);
        receiver_free(&receiver);
        return 1;
    }
    receiver.random = example_random;

    print_hex("key", key.bytes, sizeof key.bytes);
    expect(protocol_encode_hello(&key, bridge_nonce, EXAMPLE_PATIENCE, hello) == sizeof hello, "encode the HELLO");
    print_hex("hello", hello, sizeof hello);
    expect(protocol_decode_hello(&key, hello, sizeof hello, nonce_back, &patience) == PROTOCOL_VALID &&
           memcmp(nonce_back, bridge_nonce, sizeof nonce_back) == 0 && patience == EXAMPLE_PATIENCE,
           "decode the HELLO");

    expect(receiver_receive(&receiver, hello, sizeof hello, (const struct sockaddr *)&from, sizeof from, 0.0,
                            &result) == RECEIVER_WELCOME, "the receiver answers the HELLO with a WELCOME");
    print_hex("welcome", result.welcome, sizeof result.welcome);
    expect(protocol_decode_welcome(&key, result.welcome, sizeof result.welcome, &session, nonce_back, testbed_back,
                                   rig, &idle, &clock) == PROTOCOL_VALID && session == SESSION && clock == 0.0 &&
           memcmp(nonce_back, bridge_nonce, sizeof nonce_back) == 0 &&
           memcmp(testbed_back, testbed_nonce, sizeof testbed_back) == 0 && strcmp(rig, EXAMPLE_RIG) == 0 &&
           idle == RECEIVER_IDLE_FACTOR * EXAMPLE_PATIENCE, "decode the WELCOME");

    expect(protocol_session_key(&key, bridge_nonce, testbed_nonce, SESSION, session_bytes) &&
           protocol_key_init(&session_key, session_bytes), "derive the session key");
    print_hex("session_key", session_bytes, sizeof session_bytes);
    expect(receiver.pending[0].open && receiver.pending[0].number == SESSION && receiver.pending[0].key.context &&
           memcmp(receiver.pending[0].key.bytes, session_bytes, sizeof session_bytes) == 0,
           "the receiver's pending session");

    expect(protocol_encode_command(&session_key, SESSION, &sent, command) == sizeof command, "encode the COMMAND");
    print_hex("command", command, sizeof command);
    expect(receiver_receive(&receiver, command, sizeof command, (const struct sockaddr *)&from, sizeof from, 0.01,
                            &result) == RECEIVER_COMMAND && result.command.sequence == sent.sequence &&
           result.command.time == sent.time && result.command.F_a == sent.F_a && result.command.sent == sent.sent &&
           result.session == SESSION &&
           result.session_key == &receiver.current.key && receiver.current.open &&
           receiver.current.number == SESSION && !receiver.pending[0].open && !receiver.pending[0].key.context,
           "the receiver acts on the COMMAND, and its session is the current one");
    expect(receiver_receive(&receiver, command, sizeof command, (const struct sockaddr *)&from, sizeof from, 0.02,
                            &result) == RECEIVER_NOTHING && receiver.dropped[PROTOCOL_STALE] == 1,
           "the same COMMAND again is stale");

    expect(protocol_encode_state(&session_key, SESSION, &answered, state) == sizeof state, "encode the STATE");
    print_hex("state", state, sizeof state);
    expect(protocol_decode_state(&session_key, SESSION, state, sizeof state, &state_back) == PROTOCOL_VALID &&
           state_back.sequence == answered.sequence && state_back.time == answered.time &&
           state_back.x == answered.x && state_back.theta == answered.theta && state_back.x_dot == answered.x_dot &&
           state_back.theta_dot == answered.theta_dot && state_back.flags == answered.flags, "decode the STATE");
    protocol_key_free(&session_key);
    protocol_key_free(&key);
    receiver_free(&receiver);
    return failures ? 1 : 0;
}

/* splitmix64: reproducible from the seed, and good enough to pick bytes and mutations */
static uint64_t seed;

static uint64_t next_random(void) {
    uint64_t z = (seed += 0x9e3779b97f4a7c15u);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9u;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebu;
    return z ^ (z >> 31);
}

static unsigned below(unsigned n) { return (unsigned)(next_random() % n); }

static void random_bytes(uint8_t *data, size_t size) {
    for (size_t i = 0; i < size; i++) data[i] = (uint8_t)next_random();
}

/* the fuzzed receiver's randomness too, so that a seed reproduces a run to the byte */
static int seeded_random(unsigned char *buffer, int size) {
    random_bytes(buffer, (size_t)size);
    return 1;
}

static double random_double(void) { return (double)(next_random() >> 11) * 0x1p-53 * 200.0 - 100.0; }

/* the bridge of the fuzzer: its side of a session with the receiver */
struct bridge {
    struct protocol_key key;
    uint32_t session;
    struct protocol_key session_key;
    uint64_t sequence;
};

/* the bridge's end of a handshake with the receiver, which must answer its HELLO (nonce drawn
 * here): 1, or 0 with the reason on stderr */
static int handshake(struct bridge *bridge, struct receiver *receiver) {
    struct receiver_result result;
    const struct sockaddr_in from = sender();
    uint8_t data[PROTOCOL_HELLO_SIZE], nonce[PROTOCOL_NONCE_SIZE], testbed_nonce[PROTOCOL_NONCE_SIZE];
    uint8_t session_bytes[PROTOCOL_KEY_SIZE];
    random_bytes(nonce, sizeof nonce);
    protocol_key_free(&bridge->session_key); /* the session before, if any */
    char rig[PROTOCOL_RIG_SIZE + 1];
    double idle, clock;
    if (!protocol_encode_hello(&bridge->key, nonce, EXAMPLE_PATIENCE, data) ||
        receiver_receive(receiver, data, sizeof data, (const struct sockaddr *)&from, sizeof from, 0.0, &result) !=
            RECEIVER_WELCOME ||
        protocol_decode_welcome(&bridge->key, result.welcome, sizeof result.welcome, &bridge->session, nonce,
                                testbed_nonce, rig, &idle, &clock) != PROTOCOL_VALID ||
        !protocol_session_key(&bridge->key, nonce, testbed_nonce, bridge->session, session_bytes) ||
        !protocol_key_init(&bridge->session_key, session_bytes)) {
        fprintf(stderr, "testbed-selftest: FAILED: no handshake\n");
        return 0;
    }
    bridge->sequence = 0;
    return 1;
}

static void release(struct bridge *bridge, struct receiver *receiver) {
    protocol_key_free(&bridge->key);
    protocol_key_free(&bridge->session_key);
    receiver_free(receiver);
}

/* the receiver's lines, on stderr: the self-test has one thread */
static void say(const char *line) { fprintf(stderr, "testbed-selftest: %s\n", line); }

/* the simulated crane's messages (hardware.h), on stderr */
void testbed_note(const char *format, ...) {
    va_list arguments;
    fputs("testbed-selftest: ", stderr);
    va_start(arguments, format);
    vfprintf(stderr, format, arguments);
    va_end(arguments);
    fputc('\n', stderr);
}

/* a bridge with the key of these bytes and no session, and a receiver with the key: 1 (both to be
 * released), or 0 with the reason on stderr (nothing to release) */
static int prepare(struct bridge *bridge, struct receiver *receiver, const uint8_t key[PROTOCOL_KEY_SIZE],
                   receiver_log *log) {
    int ready;
    memset(bridge, 0, sizeof *bridge);
    ready = protocol_key_init(&bridge->key, key);
    ready = receiver_init(receiver, key, NULL, 0, "", log) && ready;
    if (ready) return 1;
    fprintf(stderr, "testbed-selftest: FAILED: libcrypto cannot prepare HMAC-SHA256\n");
    release(bridge, receiver);
    return 0;
}

enum { MAX_DATAGRAM = 256 };

/* the random draws one statement each: the order of an initializer list's is unspecified, and a
 * seed must give the same datagrams with any compiler */
static size_t valid_command(struct bridge *bridge, uint8_t *data) {
    struct protocol_command command;
    command.sequence = ++bridge->sequence;
    command.time = random_double();
    command.F_a = random_double();
    command.sent = random_double();
    return protocol_encode_command(&bridge->session_key, bridge->session, &command, data);
}

static size_t valid_hello(const struct bridge *bridge, uint8_t *data) {
    uint8_t nonce[PROTOCOL_NONCE_SIZE];
    random_bytes(nonce, sizeof nonce);
    return protocol_encode_hello(&bridge->key, nonce, EXAMPLE_PATIENCE, data);
}

static void put_field(uint8_t *data, size_t offset, size_t width, uint64_t value) {
    for (size_t i = 0; i < width; i++) data[offset + i] = (uint8_t)(value >> (8 * i));
}

/* one mutation of data (its size in *size, at most MAX_DATAGRAM) */
static void mutate(uint8_t *data, size_t *size, const struct bridge *bridge) {
    static const struct {
        size_t offset, width;
    } fields[] = {{0, 4}, {4, 2}, {6, 2}, {8, 4}, {12, 8}}; /* magic, version, type, session, sequence */
    switch (below(5)) {
    case 0: /* bit flip */
        if (*size) data[below((unsigned)*size)] ^= (uint8_t)(1u << below(8));
        break;
    case 1: /* byte set */
        if (*size) data[below((unsigned)*size)] = (uint8_t)next_random();
        break;
    case 2: /* truncation */
        if (*size) *size = below((unsigned)*size);
        break;
    case 3: { /* extension */
        const size_t more = 1 + below(16);
        if (*size + more <= MAX_DATAGRAM) {
            random_bytes(data + *size, more);
            *size += more;
        }
        break;
    }
    default: { /* header field change: to a value a receiver may take for another, or to any */
        const unsigned field = below(5);
        uint64_t value = next_random();
        if (below(2)) {
            const unsigned pick = below(4);
            const uint64_t near[] = {PROTOCOL_MAGIC, 1 + pick % 3, 1 + pick, pick % 2 ? 0 : bridge->session,
                                     bridge->sequence + pick % 3 - 1};
            value = near[field];
        }
        if (*size >= fields[field].offset + fields[field].width)
            put_field(data, fields[field].offset, fields[field].width, value);
        break;
    }
    }
}

static int fuzz(long n) {
    static struct receiver receiver;
    struct receiver_result result;
    struct bridge bridge;
    const struct sockaddr_in from = sender();
    uint8_t data[MAX_DATAGRAM], original[MAX_DATAGRAM], key[PROTOCOL_KEY_SIZE];
    uint64_t acted_on = 0, total = 0, valid_acted_on = 0, dropped = 0;
    size_t size;

    /* a session by a real handshake, and its first command */
    random_bytes(key, sizeof key);
    if (!prepare(&bridge, &receiver, key, say)) return 1;
    receiver.random = seeded_random;
    if (!handshake(&bridge, &receiver)) {
        release(&bridge, &receiver);
        return 1;
    }
    size = valid_command(&bridge, data);
    if (receiver_receive(&receiver, data, size, (const struct sockaddr *)&from, sizeof from, 0.0, &result) !=
        RECEIVER_COMMAND) {
        fprintf(stderr, "testbed-selftest: FAILED: the session's first command was not acted on\n");
        release(&bridge, &receiver);
        return 1;
    }

    for (long i = 0; i < n; i++, total++) { /* random datagrams; half of them reach the MAC check */
        if (i % 2) {
            const unsigned type = below(2) ? PROTOCOL_COMMAND : PROTOCOL_HELLO;
            size = protocol_size(type);
            random_bytes(data, size);
            put_field(data, 0, 4, PROTOCOL_MAGIC);
            put_field(data, 4, 2, PROTOCOL_VERSION);
            put_field(data, 6, 2, type);
            put_field(data, 8, 4, type == PROTOCOL_COMMAND ? bridge.session : 0);
        } else {
            size = below(161);
            random_bytes(data, size);
        }
        acted_on += receiver_receive(&receiver, data, size, (const struct sockaddr *)&from, sizeof from, 0.0, &result) !=
                    RECEIVER_NOTHING;
    }
    for (long i = 0; i < n; i++, total++) { /* valid datagrams, each mutated 1 to 4 times */
        const size_t original_size = i % 2 ? valid_hello(&bridge, original) : valid_command(&bridge, original);
        const unsigned mutations = 1 + below(4);
        unsigned done = 0;
        memcpy(data, original, original_size);
        size = original_size;
        while (done < mutations || (size == original_size && memcmp(data, original, size) == 0)) {
            uint8_t before[MAX_DATAGRAM];
            const size_t before_size = size;
            memcpy(before, data, size);
            mutate(data, &size, &bridge);
            done += size != before_size || memcmp(data, before, size) != 0; /* one that changed nothing is skipped */
        }
        acted_on += receiver_receive(&receiver, data, size, (const struct sockaddr *)&from, sizeof from, 0.0, &result) !=
                    RECEIVER_NOTHING;
    }
    for (int v = 1; v < PROTOCOL_VERDICTS; v++) dropped += receiver.dropped[v];
    for (int i = 0; i < 1000; i++) { /* and the receiver still acts on valid ones */
        size = valid_command(&bridge, data);
        valid_acted_on += receiver_receive(&receiver, data, size, (const struct sockaddr *)&from, sizeof from, 0.0,
                                           &result) == RECEIVER_COMMAND && result.command.sequence == bridge.sequence;
    }
    printf("{");
    for (int v = 1; v < PROTOCOL_VERDICTS; v++)
        printf("\"%s\": %" PRIu64 ", ", protocol_verdict_name((enum protocol_verdict)v), receiver.dropped[v]);
    printf("\"acted_on\": %" PRIu64 ", \"total\": %" PRIu64 ", \"valid_acted_on\": %" PRIu64 "}\n", acted_on, total,
           valid_acted_on);
    expect(acted_on == 0, "no fuzzed datagram is acted on");
    expect(dropped == total, "every fuzzed datagram is counted as one drop");
    expect(valid_acted_on == 1000, "every valid command after the fuzz is acted on");
    release(&bridge, &receiver);
    return failures ? 1 : 0;
}

/* N handshakes into one receiver, each with the receiver's pending session before it in one of
 * three ends: taken up by a COMMAND (the key becomes the current one, the current one's and the
 * other pending ones' are freed), left pending (the next HELLO's session pends beside it), or left
 * pending while the current session goes on. */
static int sessions(long n) {
    static struct receiver receiver;
    struct receiver_result result;
    struct bridge bridge, previous;
    const struct sockaddr_in from = sender();
    uint8_t key[PROTOCOL_KEY_SIZE], data[PROTOCOL_COMMAND_SIZE];
    uint64_t taken_up = 0, refused = 0, went_on = 0;
    random_bytes(key, sizeof key);
    memset(&previous, 0, sizeof previous); /* no key of its own: it only sends COMMANDs of its session */
    if (!prepare(&bridge, &receiver, key, NULL)) return 1;
    receiver.random = seeded_random;
    for (long i = 0; i < n; i++) {
        const int end = (int)(i % 3);
        if (!handshake(&bridge, &receiver)) break;
        if (end == 0) { /* taken up; the previous current session's COMMANDs are then refused */
            size_t size = valid_command(&bridge, data);
            taken_up += receiver_receive(&receiver, data, size, (const struct sockaddr *)&from, sizeof from, 0.0,
                                         &result) == RECEIVER_COMMAND && result.session == bridge.session &&
                        result.session_key == &receiver.current.key;
            if (previous.session_key.context) {
                size = valid_command(&previous, data);
                refused += receiver_receive(&receiver, data, size, (const struct sockaddr *)&from, sizeof from, 0.0,
                                            &result) == RECEIVER_NOTHING;
            }
            protocol_key_free(&previous.session_key); /* the bridge of session i is the previous one now */
            previous.session = bridge.session;
            previous.sequence = bridge.sequence;
            if (!protocol_key_init(&previous.session_key, bridge.session_key.bytes)) break;
        } else if (end == 2 && previous.session_key.context) { /* the current session goes on meanwhile */
            const size_t size = valid_command(&previous, data);
            went_on += receiver_receive(&receiver, data, size, (const struct sockaddr *)&from, sizeof from, 0.0,
                                        &result) == RECEIVER_COMMAND && result.session == previous.session;
        }
    }
    printf("{\"handshakes\": %" PRIu64 ", \"taken_up\": %" PRIu64 ", \"refused\": %" PRIu64
           ", \"went_on\": %" PRIu64 "}\n", receiver.handshakes, taken_up, refused, went_on);
    expect(receiver.handshakes == (uint64_t)n, "every HELLO is answered");
    expect(taken_up == (uint64_t)(n + 2) / 3, "every pending session's first COMMAND is acted on");
    expect(refused == (uint64_t)(n + 2) / 3 - 1, "the session before it then ends");
    expect(went_on == (uint64_t)(n / 3), "the current session goes on while another is pending");
    expect(receiver.dropped[PROTOCOL_OTHER_SESSION] == refused, "the ended sessions' COMMANDs are other_session");
    protocol_key_free(&previous.session_key);
    release(&bridge, &receiver);
    return failures ? 1 : 0;
}

static double seconds(void) {
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + (double)now.tv_nsec * 1e-9;
}

static int bench(long n) {
    static struct receiver receiver;
    struct receiver_result result;
    struct bridge bridge;
    const struct sockaddr_in from = sender();
    uint8_t key[PROTOCOL_KEY_SIZE], data[PROTOCOL_STATE_SIZE];
    long verified = 0;
    double start, command_ns, state_ns, forged_ns;
    random_bytes(key, sizeof key);
    if (!prepare(&bridge, &receiver, key, NULL)) return 1;
    if (!handshake(&bridge, &receiver)) {
        release(&bridge, &receiver);
        return 1;
    }

    start = seconds();
    for (long i = 0; i < n; i++) {
        const struct protocol_command command = {(uint64_t)i + 1, 0.005 * (double)i, 2.5, 0.0};
        verified += protocol_encode_command(&bridge.session_key, bridge.session, &command, data) &&
                    protocol_verifies(&bridge.session_key, data, PROTOCOL_COMMAND_SIZE);
    }
    command_ns = (seconds() - start) * 1e9 / (double)n;

    start = seconds();
    for (long i = 0; i < n; i++) {
        const struct protocol_state state = {(uint64_t)i + 1, 0.005 * (double)i, 0.1, 0.01, 0.0, 0.0, 0};
        verified += protocol_encode_state(&bridge.session_key, bridge.session, &state, data) &&
                    protocol_verifies(&bridge.session_key, data, PROTOCOL_STATE_SIZE);
    }
    state_ns = (seconds() - start) * 1e9 / (double)n;

    {
        const struct protocol_command command = {1, 0.005, 2.5, 0.0};
        expect(protocol_encode_command(&bridge.session_key, bridge.session, &command, data) != 0,
               "encode the COMMAND to forge");
        data[PROTOCOL_COMMAND_SIZE - 1] ^= 1; /* a forgery: the session's number, a wrong MAC */
    }
    start = seconds();
    for (long i = 0; i < n; i++)
        verified += receiver_receive(&receiver, data, PROTOCOL_COMMAND_SIZE, (const struct sockaddr *)&from,
                                     sizeof from, 0.0, &result) != RECEIVER_NOTHING;
    forged_ns = (seconds() - start) * 1e9 / (double)n;

    /* the names of bench/testbed_auth.py's Python figures, so that the two stand side by side */
    printf("{\"n\": %ld, \"command seal+verify\": %.0f, \"state seal+verify\": %.0f, "
           "\"forgery dropped\": %.0f}\n", n, command_ns, state_ns, forged_ns);
    expect(verified == 2 * n, "every sealed datagram verifies, no forgery is acted on");
    expect(receiver.dropped[PROTOCOL_BAD_MAC] == (uint64_t)n, "every forgery is counted as bad_mac");
    release(&bridge, &receiver);
    return failures ? 1 : 0;
}

/* The simulated drive's own watchdog (hardware.h): a force written once drives the cart for the
 * advance after it and --drive-timeout (10 ms) more, then the drive delivers zero by itself; a
 * force written at every tick drives it all along. */
static int drive(void) {
    char error[256];
    double v[2][41], x, theta, theta_dot;
    unsigned long long timeouts[2];
    for (int refreshed = 0; refreshed < 2; refreshed++) {
        if (hardware_set_option("--rates", NULL, error, sizeof error) != 0 ||
            hardware_set_option("--drive-timeout", "0.01", error, sizeof error) != 0 ||
            hardware_open(error, sizeof error) != 0) {
            fprintf(stderr, "testbed-selftest: FAILED: the simulated crane: %s\n", error);
            return 1;
        }
        hardware_write_force(900.0);
        v[refreshed][0] = 0.0;
        for (int k = 1; k <= 40; k++) {
            if (refreshed) hardware_write_force(900.0);
            hardware_advance(0.001);
            hardware_read_encoders(&x, &theta, &v[refreshed][k], &theta_dot);
        }
        timeouts[refreshed] = hardware_sim_drive_timeouts();
        hardware_close();
    }
    printf("drive: unrefreshed x_dot at 11, 12 and 40 ms %.6f %.6f %.6f m/s, refreshed at 40 ms %.6f m/s, watchdog "
           "advances %llu\n", v[0][11], v[0][12], v[0][40], v[1][40], timeouts[0]);
    for (int k = 1; k <= 11; k++) expect(v[0][k] > v[0][k - 1], "written once, the force drives the cart for 11 ms");
    expect(v[0][12] < v[0][11] && v[0][40] < v[0][12], "then the drive's watchdog zeroes it: the cart slows down");
    expect(timeouts[0] == 29, "29 advances at zero force");
    for (int k = 1; k <= 40; k++) expect(v[1][k] > v[1][k - 1], "written at every tick, the force drives it all along");
    expect(hardware_sim_drive_timeouts() == 29, "and the watchdog never trips");
    return failures ? 1 : 0;
}

/* a count: a positive integer, all of text */
static int count(const char *text, long *value) {
    char *end;
    *value = strtol(text, &end, 10);
    return *text && !*end && *value > 0;
}

int main(int argc, char **argv) {
    long n = 0, seed_value = 0;
    if (argc == 2 && strcmp(argv[1], "example") == 0) return example();
    if (argc == 4 && strcmp(argv[1], "fuzz") == 0 && count(argv[2], &n) &&
        (count(argv[3], &seed_value) || strcmp(argv[3], "0") == 0)) {
        seed = (uint64_t)seed_value;
        return fuzz(n);
    }
    if (argc == 3 && strcmp(argv[1], "sessions") == 0 && count(argv[2], &n)) return sessions(n);
    if (argc == 3 && strcmp(argv[1], "bench") == 0 && count(argv[2], &n)) return bench(n);
    if (argc == 2 && strcmp(argv[1], "drive") == 0) return drive();
    fprintf(stderr, "usage: testbed-selftest example | fuzz N SEED | sessions N | bench N | drive   (N > 0, SEED >= 0)\n");
    return 2;
}
