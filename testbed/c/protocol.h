/*
 * The testbed protocol, version 3 (docs/testbed-protocol.md): the four messages, their MAC and
 * the session key. Every field is serialised byte by byte, little-endian, so that the layout is
 * the same on a host of any byte order. The same as testbed/protocol.py, to the byte.
 */
#ifndef TESTBED_PROTOCOL_H
#define TESTBED_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#include <openssl/types.h> /* EVP_MAC_CTX: OpenSSL 3 */

#define PROTOCOL_MAGIC 0x59525243u /* the bytes "CRRY" */
#define PROTOCOL_VERSION 3
#define PROTOCOL_MAX_PATIENCE 1e4 /* [s] the longest patience of a HELLO and idle limit of a WELCOME */

enum { PROTOCOL_COMMAND = 1, PROTOCOL_STATE = 2, PROTOCOL_HELLO = 3, PROTOCOL_WELCOME = 4 };

enum {
    PROTOCOL_KEY_SIZE = 32,   /* [bytes] the pre-shared key and a session key */
    PROTOCOL_NONCE_SIZE = 16, /* [bytes] each side's handshake nonce */
    PROTOCOL_MAC_SIZE = 16,   /* [bytes] HMAC-SHA256 truncated to its first 128 bits */
    PROTOCOL_RIG_SIZE = 32,   /* [bytes] a rig's name in a WELCOME: UTF-8, padded with NUL bytes */
    PROTOCOL_HEADER_SIZE = 20,
    PROTOCOL_COMMAND_SIZE = 60,
    PROTOCOL_STATE_SIZE = 84,
    PROTOCOL_HELLO_SIZE = 60,
    PROTOCOL_WELCOME_SIZE = 116
};

/* the flags of a STATE */
#define PROTOCOL_WATCHDOG 0x1u       /* no valid command for the watchdog time: drive force zero */
#define PROTOCOL_TRAVEL_LIMIT 0x2u   /* the cart is at an end of its travel */
#define PROTOCOL_EMERGENCY_STOP 0x4u /* the stop switch is pressed: drive force zero */
#define PROTOCOL_RATES_VALID 0x8u    /* x_dot and theta_dot are measured */
#define PROTOCOL_KNOWN_FLAGS 0xfu

/* What a datagram is found to be, the drops in the order of the doc's table "What a receiver
 * drops and counts"; FOREIGN and STALE are the receiver's to decide. */
enum protocol_verdict {
    PROTOCOL_VALID,
    PROTOCOL_MALFORMED,
    PROTOCOL_OLD_VERSION,
    PROTOCOL_FOREIGN,
    PROTOCOL_OTHER_SESSION,
    PROTOCOL_BAD_MAC,
    PROTOCOL_STALE,
    PROTOCOL_LATE, /* a real-time testbed's: a command that took too long (receiver.c) */
    PROTOCOL_VERDICTS
};

/* the counter's name of a verdict: "malformed", "old_version", ... */
const char *protocol_verdict_name(enum protocol_verdict verdict);

struct protocol_header {
    uint32_t magic;
    uint16_t version;
    uint16_t type;
    uint32_t session;
    uint64_t sequence;
};

/* what is wrong with a header, in the order it is checked */
enum protocol_fault {
    PROTOCOL_HEADER_OK,
    PROTOCOL_SHORT,       /* fewer bytes than a header */
    PROTOCOL_BAD_MAGIC,
    PROTOCOL_OLD,         /* version 1 or 2: counted as old_version, all others as malformed */
    PROTOCOL_BAD_VERSION,
    PROTOCOL_BAD_TYPE,
    PROTOCOL_BAD_SIZE     /* not the size of its type */
};

struct protocol_command {
    uint64_t sequence;
    double time; /* [s] the end of the step the force is for */
    double F_a;  /* [N] the actuator force */
    double sent; /* [s] when the bridge sent it, on the testbed's clock as the bridge estimates it */
};

struct protocol_state {
    uint64_t sequence; /* of the COMMAND it answers */
    double time;       /* [s] the testbed's clock */
    double x;          /* [m] cart encoder */
    double theta;      /* [rad] swing encoder */
    double x_dot;      /* [m/s], valid with PROTOCOL_RATES_VALID */
    double theta_dot;  /* [rad/s], valid with PROTOCOL_RATES_VALID */
    uint32_t flags;
};

/* the size of a message of this type [bytes]; 0 for an unknown type */
size_t protocol_size(unsigned type);

/* The header's fields (read whenever size >= PROTOCOL_HEADER_SIZE) and what is wrong with it:
 * size, magic, version, type, the size of that type, in the order of testbed/protocol.py. */
enum protocol_fault protocol_read_header(const uint8_t *data, size_t size, struct protocol_header *header);

/* a sentence saying what the fault is, into text (at most text_size bytes with its terminator) */
void protocol_describe_fault(enum protocol_fault fault, const struct protocol_header *header, size_t size,
                             char *text, size_t text_size);

/*
 * A key (the pre-shared key K or a session's K_S) and its HMAC-SHA256 context, keyed once by
 * protocol_key_init so that each MAC costs only the reset of the context and the two hashes,
 * not the fetch of the digest and the derivation of the key's pads. The functions below take it
 * const: its value does not change, but they work in its context, so one key is used by one
 * thread at a time. Not to be copied as a struct (the copy would share the context): move it,
 * leaving the source with context NULL, or init another one from the bytes.
 */
struct protocol_key {
    uint8_t bytes[PROTOCOL_KEY_SIZE];
    EVP_MAC_CTX *context; /* keyed with bytes; NULL: none (before init, after free, or init failed) */
};

/* The key of these bytes, its context keyed: 1, or 0 when libcrypto fails (then the key has no
 * context and each MAC with it fails). Allocates the context: once per key, not per datagram. */
int protocol_key_init(struct protocol_key *key, const uint8_t bytes[PROTOCOL_KEY_SIZE]);

/* Frees the key's context and wipes its bytes; harmless on a key without a context. */
void protocol_key_free(struct protocol_key *key);

/* the first PROTOCOL_MAC_SIZE bytes of HMAC-SHA256(key, data); 0 when libcrypto fails, 1 otherwise */
int protocol_mac(const struct protocol_key *key, const uint8_t *data, size_t size, uint8_t mac[PROTOCOL_MAC_SIZE]);

/* whether a datagram's last PROTOCOL_MAC_SIZE bytes are the MAC of the rest, compared in constant
 * time; 0 also when libcrypto fails */
int protocol_verifies(const struct protocol_key *key, const uint8_t *datagram, size_t size);

/* K_S = HMAC-SHA256(key, "CRRY v3 session key" | bridge nonce | testbed nonce | session, uint32 LE),
 * its bytes (for protocol_key_init); 0 when libcrypto fails */
int protocol_session_key(const struct protocol_key *key, const uint8_t bridge_nonce[PROTOCOL_NONCE_SIZE],
                         const uint8_t testbed_nonce[PROTOCOL_NONCE_SIZE], uint32_t session,
                         uint8_t session_key[PROTOCOL_KEY_SIZE]);

/* The encoders write the whole datagram, MAC included, into out (the message's size) and return
 * its size, or 0 when libcrypto fails. A HELLO and a WELCOME are MACed with the pre-shared key,
 * a COMMAND and a STATE with the session's key. */
size_t protocol_encode_hello(const struct protocol_key *key, const uint8_t nonce[PROTOCOL_NONCE_SIZE], double patience,
                             uint8_t out[PROTOCOL_HELLO_SIZE]);
/* ``rig``: the rig's name, at most PROTOCOL_RIG_SIZE bytes (protocol_rig_fits) */
size_t protocol_encode_welcome(const struct protocol_key *key, uint32_t session,
                               const uint8_t bridge_nonce[PROTOCOL_NONCE_SIZE],
                               const uint8_t testbed_nonce[PROTOCOL_NONCE_SIZE], const char *rig, double idle,
                               double clock, uint8_t out[PROTOCOL_WELCOME_SIZE]);

/* whether ``rig`` can be a WELCOME's rig name: at most PROTOCOL_RIG_SIZE bytes of UTF-8 */
int protocol_rig_fits(const char *rig);
size_t protocol_encode_command(const struct protocol_key *session_key, uint32_t session,
                               const struct protocol_command *command, uint8_t out[PROTOCOL_COMMAND_SIZE]);
size_t protocol_encode_state(const struct protocol_key *session_key, uint32_t session,
                             const struct protocol_state *state, uint8_t out[PROTOCOL_STATE_SIZE]);

/* The decoders check a datagram as testbed/protocol.py's decode does: header, type, session, MAC,
 * then the values; they return PROTOCOL_VALID and fill in the message, or the first check's
 * verdict (PROTOCOL_BAD_MAC also when libcrypto fails: the datagram is dropped). Freshness (the
 * sequence, a nonce seen before) is the receiver's business. */
/* a HELLO's patience [s] must be in (0, PROTOCOL_MAX_PATIENCE] */
enum protocol_verdict protocol_decode_hello(const struct protocol_key *key, const uint8_t *data, size_t size,
                                            uint8_t nonce[PROTOCOL_NONCE_SIZE], double *patience);
/* a HELLO's and a WELCOME's sequence must be 0; a WELCOME's session is its content, checked to be
 * not 0, its idle limit as a HELLO's patience, its clock finite, its rig name UTF-8 padded with NUL bytes (into rig,
 * terminated); all after the MAC */
enum protocol_verdict protocol_decode_welcome(const struct protocol_key *key, const uint8_t *data, size_t size,
                                              uint32_t *session, uint8_t bridge_nonce[PROTOCOL_NONCE_SIZE],
                                              uint8_t testbed_nonce[PROTOCOL_NONCE_SIZE],
                                              char rig[PROTOCOL_RIG_SIZE + 1], double *idle, double *clock);
enum protocol_verdict protocol_decode_command(const struct protocol_key *session_key, uint32_t session,
                                              const uint8_t *data, size_t size, struct protocol_command *command);
enum protocol_verdict protocol_decode_state(const struct protocol_key *session_key, uint32_t session,
                                            const uint8_t *data, size_t size, struct protocol_state *state);

#endif
