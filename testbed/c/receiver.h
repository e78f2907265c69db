/*
 * The testbed's receive logic (docs/testbed-protocol.md, "The handshake and the session key" and
 * "What a receiver drops and counts"), without sockets: one datagram and its sender in, what to do
 * out, every drop counted. The network thread of crane_testbed.c and the fuzzer of selftest.c
 * drive the same code.
 */
#ifndef TESTBED_RECEIVER_H
#define TESTBED_RECEIVER_H

#include <stdint.h>
#include <sys/socket.h>

#include "protocol.h"

enum { RECEIVER_NONCES = 4096 };                   /* the HELLO nonces remembered, the latest ones */
enum { RECEIVER_BUCKETS = 2 * RECEIVER_NONCES };   /* of the nonce lookup, a power of 2 */
/* sessions pending at once, as testbed/receiver.py's PENDING: a HELLO that comes, replayed or
 * reordered, between an honest bridge's HELLO and its first COMMAND takes a slot of its own (the
 * oldest when all are taken), not the bridge's */
enum { RECEIVER_PENDING = 4 };
/* a session ends when no COMMAND was acted on for this many times the bridge's patience (its
 * HELLO's), as testbed/receiver.py's IDLE_FACTOR */
#define RECEIVER_IDLE_FACTOR 2.0

struct receiver_session {
    int open;
    uint32_t number;
    struct protocol_key key; /* K_S, the session's own: keyed when the session is created, freed when it is
                                replaced; no context while not open */
    uint64_t last_sequence;  /* of the last COMMAND acted on; 0 before the first */
    double idle;             /* [s] the session's idle limit, told in its WELCOME */
    double active;           /* [s] on the caller's monotonic clock: the WELCOME, then the last COMMAND acted on */
    double delay;            /* [s] the least delay of its commands (arrival less sent): the path's and the clocks'
                                offset; INFINITY before the first */
};

/* Where a receiver says what it drops: a whole line, without its end (the program's queue, which
 * never blocks the caller). */
typedef void receiver_log(const char *line);

/* Not thread-safe: one thread calls receiver_receive (the keys' contexts are worked in). */
struct receiver {
    struct protocol_key key; /* the pre-shared key K */
    struct receiver_session current;
    struct receiver_session pending[RECEIVER_PENDING]; /* a ring: the next HELLO takes pending[next_pending] */
    unsigned next_pending;
    int has_peer; /* only datagrams from peer are served */
    struct sockaddr_storage peer;
    socklen_t peer_size;
    /* the nonces of the last RECEIVER_NONCES HELLOs acted on: a ring, and chained buckets into it */
    uint8_t nonces[RECEIVER_NONCES][PROTOCOL_NONCE_SIZE];
    int16_t bucket[RECEIVER_BUCKETS]; /* the ring slot of a bucket's first nonce, -1 for none */
    int16_t chain[RECEIVER_NONCES];   /* the next slot in the same bucket, -1 at the end */
    unsigned next_nonce, nonce_count;
    uint64_t dropped[PROTOCOL_VERDICTS]; /* by verdict; dropped[PROTOCOL_VALID] stays 0 */
    uint64_t handshakes;                 /* WELCOMEs given */
    uint64_t ended;                      /* sessions ended by their idle limit */
    char rig[PROTOCOL_RIG_SIZE + 1];     /* the rig's name, which every WELCOME carries */
    double late_after; /* [s] a real-time testbed's watchdog period: a command delayed by more than its session's
                          least delay plus this is dropped as late; 0: no such check (lockstep) */
    receiver_log *log;                   /* the first drop of each kind is said here; NULL: silent */
    int (*random)(unsigned char *buffer, int size); /* RAND_bytes; replaced by the worked example */
};

enum receiver_action {
    RECEIVER_NOTHING, /* dropped (and counted), or no randomness or libcrypto failed (logged) */
    RECEIVER_WELCOME, /* send result.welcome back to the sender */
    RECEIVER_COMMAND  /* act on result.command and answer it in result.session */
};

struct receiver_result {
    uint8_t welcome[PROTOCOL_WELCOME_SIZE];
    struct protocol_command command;
    uint32_t session;                       /* the COMMAND's session, now the current one */
    const struct protocol_key *session_key; /* its key, to MAC the STATE with: the receiver's, valid until
                                               the next receiver_receive or receiver_free */
};

/* A receiver with the pre-shared key (all zero for none), no session, nothing seen; peer NULL
 * for none; rig the rig's name (protocol_rig_fits, checked by the caller; "" for none). Draws its
 * randomness with RAND_bytes. 1, or 0 when libcrypto cannot prepare the key's HMAC context or the
 * name does not fit (then it acts on no datagram). Either way receiver_free frees it. */
int receiver_init(struct receiver *receiver, const uint8_t key[PROTOCOL_KEY_SIZE], const struct sockaddr *peer,
                  socklen_t peer_size, const char *rig, receiver_log *log);

/* Frees the keys' contexts (the pre-shared key's and the sessions') and wipes the keys. */
void receiver_free(struct receiver *receiver);

/* One datagram from the sender at from, received at ``now`` [s] on a monotonic clock: what to do,
 * with what in result. Sessions idle past their limit end first. */
enum receiver_action receiver_receive(struct receiver *receiver, const uint8_t *data, size_t size,
                                      const struct sockaddr *from, socklen_t from_size, double now,
                                      struct receiver_result *result);

/* "HOST:PORT" of a socket address, numeric, into text */
void receiver_address_text(const struct sockaddr *address, socklen_t size, char *text, size_t text_size);

#endif
