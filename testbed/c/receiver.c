#include "receiver.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include <netdb.h>
#include <netinet/in.h>
#include <openssl/crypto.h>
#include <openssl/rand.h>

int receiver_init(struct receiver *receiver, const uint8_t key[PROTOCOL_KEY_SIZE], const struct sockaddr *peer,
                  socklen_t peer_size, const char *rig, receiver_log *log) {
    int keyed;
    memset(receiver, 0, sizeof *receiver); /* the sessions' keys without a context */
    keyed = protocol_key_init(&receiver->key, key);
    if (!protocol_rig_fits(rig)) keyed = 0;
    else memcpy(receiver->rig, rig, strlen(rig) + 1);
    if (peer && peer_size <= sizeof receiver->peer) {
        receiver->has_peer = 1;
        memcpy(&receiver->peer, peer, peer_size);
        receiver->peer_size = peer_size;
    }
    memset(receiver->bucket, 0xff, sizeof receiver->bucket); /* all -1: empty */
    receiver->log = log;
    receiver->random = RAND_bytes;
    return keyed;
}

/* Closes a session: its key freed, no bytes left. */
static void close_session(struct receiver_session *session) {
    protocol_key_free(&session->key);
    OPENSSL_cleanse(session, sizeof *session);
}

/* Gives up every pending session. */
static void give_up_pending(struct receiver *receiver) {
    for (int i = 0; i < RECEIVER_PENDING; i++) close_session(&receiver->pending[i]);
    receiver->next_pending = 0;
}

/* Ends the current session and gives up the pending ones that have been idle past their limit. */
static void end_idle(struct receiver *receiver, double now) {
    if (receiver->current.open && now - receiver->current.active > receiver->current.idle) {
        if (receiver->log) {
            char line[160];
            snprintf(line, sizeof line, "session %lu ended: no command for %.3g s, its idle limit",
                     (unsigned long)receiver->current.number, receiver->current.idle);
            receiver->log(line);
        }
        close_session(&receiver->current);
        receiver->ended++;
    }
    for (int i = 0; i < RECEIVER_PENDING; i++)
        if (receiver->pending[i].open && now - receiver->pending[i].active > receiver->pending[i].idle)
            close_session(&receiver->pending[i]);
}

void receiver_free(struct receiver *receiver) {
    protocol_key_free(&receiver->key);
    protocol_key_free(&receiver->current.key);
    receiver->current.open = 0;
    give_up_pending(receiver);
}

/* Whether ``number`` is the current or a pending session's. */
static int in_use(const struct receiver *receiver, uint32_t number) {
    if (receiver->current.open && receiver->current.number == number) return 1;
    for (int i = 0; i < RECEIVER_PENDING; i++)
        if (receiver->pending[i].open && receiver->pending[i].number == number) return 1;
    return 0;
}

void receiver_address_text(const struct sockaddr *address, socklen_t size, char *text, size_t text_size) {
    char host[64], port[16];
    if (getnameinfo(address, size, host, sizeof host, port, sizeof port, NI_NUMERICHOST | NI_NUMERICSERV) != 0)
        snprintf(text, text_size, "an address of family %d", (int)address->sa_family);
    else
        snprintf(text, text_size, "%s:%s", host, port);
}

static int is_peer(const struct receiver *receiver, const struct sockaddr *from, socklen_t from_size) {
    if (from->sa_family != receiver->peer.ss_family) return 0;
    if (from->sa_family == AF_INET && from_size >= (socklen_t)sizeof(struct sockaddr_in)) {
        struct sockaddr_in a, b;
        memcpy(&a, from, sizeof a);
        memcpy(&b, &receiver->peer, sizeof b);
        return a.sin_port == b.sin_port && a.sin_addr.s_addr == b.sin_addr.s_addr;
    }
    if (from->sa_family == AF_INET6 && from_size >= (socklen_t)sizeof(struct sockaddr_in6)) {
        struct sockaddr_in6 a, b;
        memcpy(&a, from, sizeof a);
        memcpy(&b, &receiver->peer, sizeof b);
        return a.sin6_port == b.sin6_port && memcmp(&a.sin6_addr, &b.sin6_addr, sizeof a.sin6_addr) == 0;
    }
    return 0;
}

/* Count a drop; whether it is the first of its kind, to be logged. Only the first is, so that a
 * flood of forgeries costs no more than its counting. */
static int first(struct receiver *receiver, enum protocol_verdict verdict) {
    return ++receiver->dropped[verdict] == 1 && receiver->log;
}

static void say(const struct receiver *receiver, enum protocol_verdict verdict, const struct sockaddr *from,
                socklen_t from_size, const char *format, ...) {
    char sender[96], reason[512], line[768];
    va_list arguments;
    receiver_address_text(from, from_size, sender, sizeof sender);
    va_start(arguments, format);
    vsnprintf(reason, sizeof reason, format, arguments);
    va_end(arguments);
    snprintf(line, sizeof line, "dropped a datagram from %s (%s): %s; further ones are counted, not logged", sender,
             protocol_verdict_name(verdict), reason);
    receiver->log(line);
}

/* Only HELLOs with a valid MAC are remembered, so the buckets see the honest bridges' random
 * nonces: two of their bytes spread them well, and no forger can flood one bucket. */
static unsigned bucket_of(const uint8_t nonce[PROTOCOL_NONCE_SIZE]) {
    return (unsigned)(nonce[0] | nonce[1] << 8) & (RECEIVER_BUCKETS - 1);
}

static int seen(const struct receiver *receiver, const uint8_t nonce[PROTOCOL_NONCE_SIZE]) {
    for (int slot = receiver->bucket[bucket_of(nonce)]; slot >= 0; slot = receiver->chain[slot])
        if (memcmp(receiver->nonces[slot], nonce, PROTOCOL_NONCE_SIZE) == 0) return 1;
    return 0;
}

static void remember(struct receiver *receiver, const uint8_t nonce[PROTOCOL_NONCE_SIZE]) {
    const int16_t slot = (int16_t)receiver->next_nonce;
    if (receiver->nonce_count == RECEIVER_NONCES) { /* the ring is full: forget its oldest nonce */
        int16_t *link = &receiver->bucket[bucket_of(receiver->nonces[slot])];
        while (*link != slot) link = &receiver->chain[*link];
        *link = receiver->chain[slot];
    } else {
        receiver->nonce_count++;
    }
    memcpy(receiver->nonces[slot], nonce, PROTOCOL_NONCE_SIZE);
    receiver->chain[slot] = receiver->bucket[bucket_of(nonce)];
    receiver->bucket[bucket_of(nonce)] = slot;
    receiver->next_nonce = (receiver->next_nonce + 1) % RECEIVER_NONCES;
}

static enum receiver_action hello(struct receiver *receiver, const uint8_t *data, size_t size,
                                  const struct protocol_header *header, const struct sockaddr *from,
                                  socklen_t from_size, double now, struct receiver_result *result) {
    uint8_t bridge_nonce[PROTOCOL_NONCE_SIZE], testbed_nonce[PROTOCOL_NONCE_SIZE], number_bytes[4];
    uint8_t session_key[PROTOCOL_KEY_SIZE];
    struct receiver_session session;
    double patience = 0.0;
    const enum protocol_verdict verdict = protocol_decode_hello(&receiver->key, data, size, bridge_nonce, &patience);
    memset(&session, 0, sizeof session);
    session.open = 1;
    if (verdict == PROTOCOL_OTHER_SESSION) {
        if (first(receiver, verdict))
            say(receiver, verdict, from, from_size, "a HELLO of session %lu: a HELLO opens a session and carries 0",
                (unsigned long)header->session);
        return RECEIVER_NOTHING;
    }
    if (verdict == PROTOCOL_BAD_MAC) {
        if (first(receiver, verdict))
            say(receiver, verdict, from, from_size, "the MAC of a HELLO does not match: the sender's key is not this "
                "testbed's key (--key), or it is a forgery");
        return RECEIVER_NOTHING;
    }
    if (verdict != PROTOCOL_VALID) {
        if (first(receiver, verdict)) {
            if (header->sequence != 0)
                say(receiver, verdict, from, from_size, "a HELLO of sequence %llu, not 0",
                    (unsigned long long)header->sequence);
            else
                say(receiver, verdict, from, from_size, "a HELLO's patience %g s, expected a time in (0, %g] s",
                    patience, PROTOCOL_MAX_PATIENCE);
        }
        return RECEIVER_NOTHING;
    }
    if (seen(receiver, bridge_nonce)) {
        if (first(receiver, PROTOCOL_STALE))
            say(receiver, PROTOCOL_STALE, from, from_size, "a HELLO whose nonce was seen before: a replay");
        return RECEIVER_NOTHING;
    }
    remember(receiver, bridge_nonce);
    do { /* not 0, which no session has, nor the current one, which the new one would be mistaken for */
        if (receiver->random(number_bytes, sizeof number_bytes) != 1) goto no_randomness;
        session.number = (uint32_t)number_bytes[0] | (uint32_t)number_bytes[1] << 8 |
                         (uint32_t)number_bytes[2] << 16 | (uint32_t)number_bytes[3] << 24;
    } while (session.number == 0 || in_use(receiver, session.number));
    if (receiver->random(testbed_nonce, sizeof testbed_nonce) != 1) goto no_randomness;
    session.idle = RECEIVER_IDLE_FACTOR * patience < PROTOCOL_MAX_PATIENCE ? RECEIVER_IDLE_FACTOR * patience
                                                                           : PROTOCOL_MAX_PATIENCE;
    session.active = now;
    session.delay = INFINITY;
    if (!protocol_session_key(&receiver->key, bridge_nonce, testbed_nonce, session.number, session_key) ||
        !protocol_key_init(&session.key, session_key) ||
        !protocol_encode_welcome(&receiver->key, session.number, bridge_nonce, testbed_nonce, receiver->rig,
                                 session.idle, now, result->welcome)) {
        OPENSSL_cleanse(session_key, sizeof session_key);
        protocol_key_free(&session.key);
        if (receiver->log)
            receiver->log("libcrypto failed to derive or prepare a session key, or to MAC its WELCOME: no session, "
                          "no WELCOME");
        return RECEIVER_NOTHING;
    }
    OPENSSL_cleanse(session_key, sizeof session_key);
    /* the oldest pending session, if all slots are taken, is given up */
    struct receiver_session *slot = &receiver->pending[receiver->next_pending];
    receiver->next_pending = (receiver->next_pending + 1) % RECEIVER_PENDING;
    protocol_key_free(&slot->key);
    *slot = session; /* the key moves in */
    OPENSSL_cleanse(&session, sizeof session); /* and leaves no copy of its bytes on the stack */
    receiver->handshakes++;
    return RECEIVER_WELCOME;
no_randomness:
    if (receiver->log) receiver->log("RAND_bytes failed: no random session, no WELCOME");
    return RECEIVER_NOTHING;
}

static enum receiver_action command(struct receiver *receiver, const uint8_t *data, size_t size,
                                    const struct protocol_header *header, const struct sockaddr *from,
                                    socklen_t from_size, double now, struct receiver_result *result) {
    struct receiver_session *session = NULL;
    struct protocol_command command;
    enum protocol_verdict verdict;
    if (receiver->current.open && header->session == receiver->current.number)
        session = &receiver->current;
    for (int i = 0; !session && i < RECEIVER_PENDING; i++)
        if (receiver->pending[i].open && header->session == receiver->pending[i].number) session = &receiver->pending[i];
    if (!session) {
        if (first(receiver, PROTOCOL_OTHER_SESSION))
            say(receiver, PROTOCOL_OTHER_SESSION, from, from_size, "a COMMAND of session %lu, neither the current "
                "nor the pending one: a bridge of an ended session, or a replay", (unsigned long)header->session);
        return RECEIVER_NOTHING;
    }
    verdict = protocol_decode_command(&session->key, session->number, data, size, &command);
    if (verdict == PROTOCOL_BAD_MAC) {
        if (first(receiver, verdict))
            say(receiver, verdict, from, from_size, "the MAC of a COMMAND of session %lu does not match: a forgery "
                "or corruption", (unsigned long)session->number);
        return RECEIVER_NOTHING;
    }
    if (verdict != PROTOCOL_VALID) {
        if (first(receiver, verdict))
            say(receiver, verdict, from, from_size, "COMMAND %llu has a non-finite value (time %g s, F_a %g N)",
                (unsigned long long)command.sequence, command.time, command.F_a);
        return RECEIVER_NOTHING;
    }
    if (command.sequence <= session->last_sequence) {
        if (first(receiver, PROTOCOL_STALE))
            say(receiver, PROTOCOL_STALE, from, from_size, "COMMAND %llu of session %lu is not above %llu, the last "
                "acted on: a replay or a duplicate", (unsigned long long)command.sequence,
                (unsigned long)session->number, (unsigned long long)session->last_sequence);
        return RECEIVER_NOTHING;
    }
    session->last_sequence = command.sequence; /* a late one too: it is never to be acted on */
    if (receiver->late_after > 0.0) {
        const double delay = now - command.sent;
        if (delay < session->delay) session->delay = delay;
        if (delay - session->delay > receiver->late_after) {
            if (first(receiver, PROTOCOL_LATE))
                say(receiver, PROTOCOL_LATE, from, from_size, "COMMAND %llu took %.3g s longer than the session's "
                    "quickest, more than the watchdog's %g s: withheld, or a network that slow",
                    (unsigned long long)command.sequence, delay - session->delay, receiver->late_after);
            return RECEIVER_NOTHING;
        }
    }
    session->active = now;
    if (session != &receiver->current) { /* a pending one's first valid COMMAND: the bridge has the key; the old
                                            session ends, and the other pending ones are given up */
        protocol_key_free(&receiver->current.key);
        receiver->current = *session; /* the key moves to current */
        OPENSSL_cleanse(session, sizeof *session); /* not open, no context, no bytes left */
        give_up_pending(receiver);
        session = &receiver->current;
    }
    result->command = command;
    result->session = session->number;
    result->session_key = &session->key;
    return RECEIVER_COMMAND;
}

enum receiver_action receiver_receive(struct receiver *receiver, const uint8_t *data, size_t size,
                                      const struct sockaddr *from, socklen_t from_size, double now,
                                      struct receiver_result *result) {
    struct protocol_header header;
    end_idle(receiver, now);
    const enum protocol_fault fault = protocol_read_header(data, size, &header);
    if (fault != PROTOCOL_HEADER_OK) {
        const enum protocol_verdict verdict = fault == PROTOCOL_OLD ? PROTOCOL_OLD_VERSION : PROTOCOL_MALFORMED;
        if (first(receiver, verdict)) {
            char text[200];
            protocol_describe_fault(fault, &header, size, text, sizeof text);
            say(receiver, verdict, from, from_size, "%s", text);
        }
        return RECEIVER_NOTHING;
    }
    if (receiver->has_peer && !is_peer(receiver, from, from_size)) {
        if (first(receiver, PROTOCOL_FOREIGN)) {
            char peer[96];
            receiver_address_text((const struct sockaddr *)&receiver->peer, receiver->peer_size, peer, sizeof peer);
            say(receiver, PROTOCOL_FOREIGN, from, from_size, "not the peer %s (--peer)", peer);
        }
        return RECEIVER_NOTHING;
    }
    if (header.type == PROTOCOL_STATE || header.type == PROTOCOL_WELCOME) {
        if (first(receiver, PROTOCOL_MALFORMED))
            say(receiver, PROTOCOL_MALFORMED, from, from_size, "a %s, which a testbed does not take",
                header.type == PROTOCOL_STATE ? "STATE" : "WELCOME");
        return RECEIVER_NOTHING;
    }
    if (header.type == PROTOCOL_HELLO) return hello(receiver, data, size, &header, from, from_size, now, result);
    return command(receiver, data, size, &header, from, from_size, now, result);
}
