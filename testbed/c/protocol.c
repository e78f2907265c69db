#include "protocol.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include <openssl/core_names.h>
#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/opensslv.h>
#include <openssl/params.h>

#if OPENSSL_VERSION_MAJOR < 3
#error "the testbed needs OpenSSL 3 or later (EVP_MAC)"
#endif

enum { DIGEST_SIZE = 32 }; /* [bytes] of HMAC-SHA256 */

static const char SESSION_LABEL[] = "CRRY v3 session key"; /* its 19 bytes, not the terminator */

const char *protocol_verdict_name(enum protocol_verdict verdict) {
    static const char *const names[PROTOCOL_VERDICTS] = {"valid", "malformed", "old_version", "foreign",
                                                         "other_session", "bad_mac", "stale", "late"};
    return (unsigned)verdict < PROTOCOL_VERDICTS ? names[verdict] : "?";
}

static void put_u16(uint8_t *p, uint16_t v) {
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v) {
    for (int i = 0; i < 4; i++) p[i] = (uint8_t)(v >> (8 * i));
}

static void put_u64(uint8_t *p, uint64_t v) {
    for (int i = 0; i < 8; i++) p[i] = (uint8_t)(v >> (8 * i));
}

/* a double's IEEE 754 bits, whatever the host's byte order */
static void put_f64(uint8_t *p, double v) {
    uint64_t bits;
    memcpy(&bits, &v, sizeof bits);
    put_u64(p, bits);
}

static uint16_t get_u16(const uint8_t *p) { return (uint16_t)(p[0] | p[1] << 8); }

static uint32_t get_u32(const uint8_t *p) {
    uint32_t v = 0;
    for (int i = 3; i >= 0; i--) v = v << 8 | p[i];
    return v;
}

static uint64_t get_u64(const uint8_t *p) {
    uint64_t v = 0;
    for (int i = 7; i >= 0; i--) v = v << 8 | p[i];
    return v;
}

static double get_f64(const uint8_t *p) {
    const uint64_t bits = get_u64(p);
    double v;
    memcpy(&v, &bits, sizeof v);
    return v;
}

static const char *type_name(unsigned type) {
    static const char *const names[] = {"?", "COMMAND", "STATE", "HELLO", "WELCOME"};
    return type <= PROTOCOL_WELCOME ? names[type] : "?";
}

size_t protocol_size(unsigned type) {
    switch (type) {
    case PROTOCOL_COMMAND: return PROTOCOL_COMMAND_SIZE;
    case PROTOCOL_STATE: return PROTOCOL_STATE_SIZE;
    case PROTOCOL_HELLO: return PROTOCOL_HELLO_SIZE;
    case PROTOCOL_WELCOME: return PROTOCOL_WELCOME_SIZE;
    default: return 0;
    }
}

enum protocol_fault protocol_read_header(const uint8_t *data, size_t size, struct protocol_header *header) {
    if (size < PROTOCOL_HEADER_SIZE) return PROTOCOL_SHORT;
    header->magic = get_u32(data);
    header->version = get_u16(data + 4);
    header->type = get_u16(data + 6);
    header->session = get_u32(data + 8);
    header->sequence = get_u64(data + 12);
    if (header->magic != PROTOCOL_MAGIC) return PROTOCOL_BAD_MAGIC;
    /* the version before the type and the size, so that an old version's datagram (of other sizes)
     * is recognised as one */
    if (header->version != PROTOCOL_VERSION)
        return header->version == 1 || header->version == 2 ? PROTOCOL_OLD : PROTOCOL_BAD_VERSION;
    if (!protocol_size(header->type)) return PROTOCOL_BAD_TYPE;
    if (size != protocol_size(header->type)) return PROTOCOL_BAD_SIZE;
    return PROTOCOL_HEADER_OK;
}

void protocol_describe_fault(enum protocol_fault fault, const struct protocol_header *header, size_t size,
                             char *text, size_t text_size) {
    switch (fault) {
    case PROTOCOL_HEADER_OK:
        snprintf(text, text_size, "a well-formed %s", type_name(header->type));
        break;
    case PROTOCOL_SHORT:
        snprintf(text, text_size, "size %zu bytes, shorter than the %d-byte header", size, PROTOCOL_HEADER_SIZE);
        break;
    case PROTOCOL_BAD_MAGIC:
        snprintf(text, text_size, "magic 0x%08lx, expected 0x%08lx", (unsigned long)header->magic,
                 (unsigned long)PROTOCOL_MAGIC);
        break;
    case PROTOCOL_OLD:
        snprintf(text, text_size, "protocol version %u, which is no longer spoken: this end speaks only version %d "
                 "(docs/testbed-protocol.md); update the other end", (unsigned)header->version, PROTOCOL_VERSION);
        break;
    case PROTOCOL_BAD_VERSION:
        snprintf(text, text_size, "protocol version %u, expected %d", (unsigned)header->version, PROTOCOL_VERSION);
        break;
    case PROTOCOL_BAD_TYPE:
        snprintf(text, text_size, "message type %u, expected one of [1, 2, 3, 4]", (unsigned)header->type);
        break;
    case PROTOCOL_BAD_SIZE:
        snprintf(text, text_size, "size %zu bytes, expected %zu for a %s", size, protocol_size(header->type),
                 type_name(header->type));
        break;
    }
}

int protocol_key_init(struct protocol_key *key, const uint8_t bytes[PROTOCOL_KEY_SIZE]) {
    char digest[] = "SHA256"; /* OSSL_PARAM_construct_utf8_string takes it non-const */
    OSSL_PARAM parameters[2];
    EVP_MAC *hmac = EVP_MAC_fetch(NULL, "HMAC", NULL);
    key->context = hmac ? EVP_MAC_CTX_new(hmac) : NULL;
    EVP_MAC_free(hmac); /* the context holds its own reference */
    memmove(key->bytes, bytes, PROTOCOL_KEY_SIZE); /* bytes may be key->bytes */
    parameters[0] = OSSL_PARAM_construct_utf8_string(OSSL_MAC_PARAM_DIGEST, digest, 0);
    parameters[1] = OSSL_PARAM_construct_end();
    if (key->context && EVP_MAC_init(key->context, key->bytes, PROTOCOL_KEY_SIZE, parameters) == 1 &&
        EVP_MAC_CTX_get_mac_size(key->context) == DIGEST_SIZE)
        return 1;
    protocol_key_free(key);
    return 0;
}

void protocol_key_free(struct protocol_key *key) {
    EVP_MAC_CTX_free(key->context); /* nothing for NULL */
    key->context = NULL;
    OPENSSL_cleanse(key->bytes, sizeof key->bytes);
}

/* the whole HMAC-SHA256: the key's context reset to its keyed state (no key given: its pads are
 * kept), then the data. Nothing allocated here; libcrypto 3.0 itself still copies its SHA-256
 * state with a small malloc in EVP_MAC_init and in EVP_MAC_final (its one-shot HMAC() made 13). */
static int hmac(const struct protocol_key *key, const uint8_t *data, size_t size, uint8_t digest[DIGEST_SIZE]) {
    size_t length = 0;
    return key->context && EVP_MAC_init(key->context, NULL, 0, NULL) == 1 &&
           EVP_MAC_update(key->context, data, size) == 1 &&
           EVP_MAC_final(key->context, digest, &length, DIGEST_SIZE) == 1 && length == DIGEST_SIZE;
}

int protocol_mac(const struct protocol_key *key, const uint8_t *data, size_t size, uint8_t mac[PROTOCOL_MAC_SIZE]) {
    uint8_t digest[DIGEST_SIZE];
    if (!hmac(key, data, size, digest)) return 0;
    memcpy(mac, digest, PROTOCOL_MAC_SIZE);
    return 1;
}

int protocol_verifies(const struct protocol_key *key, const uint8_t *datagram, size_t size) {
    uint8_t mac[PROTOCOL_MAC_SIZE];
    if (size < PROTOCOL_MAC_SIZE || !protocol_mac(key, datagram, size - PROTOCOL_MAC_SIZE, mac)) return 0;
    return CRYPTO_memcmp(mac, datagram + size - PROTOCOL_MAC_SIZE, PROTOCOL_MAC_SIZE) == 0;
}

int protocol_session_key(const struct protocol_key *key, const uint8_t bridge_nonce[PROTOCOL_NONCE_SIZE],
                         const uint8_t testbed_nonce[PROTOCOL_NONCE_SIZE], uint32_t session,
                         uint8_t session_key[PROTOCOL_KEY_SIZE]) {
    uint8_t message[sizeof SESSION_LABEL - 1 + 2 * PROTOCOL_NONCE_SIZE + 4];
    uint8_t *p = message;
    memcpy(p, SESSION_LABEL, sizeof SESSION_LABEL - 1);
    p += sizeof SESSION_LABEL - 1;
    memcpy(p, bridge_nonce, PROTOCOL_NONCE_SIZE);
    p += PROTOCOL_NONCE_SIZE;
    memcpy(p, testbed_nonce, PROTOCOL_NONCE_SIZE);
    p += PROTOCOL_NONCE_SIZE;
    put_u32(p, session);
    return hmac(key, message, sizeof message, session_key); /* PROTOCOL_KEY_SIZE == DIGEST_SIZE */
}

static void put_header(uint8_t *out, unsigned type, uint32_t session, uint64_t sequence) {
    put_u32(out, PROTOCOL_MAGIC);
    put_u16(out + 4, PROTOCOL_VERSION);
    put_u16(out + 6, (uint16_t)type);
    put_u32(out + 8, session);
    put_u64(out + 12, sequence);
}

/* the MAC into the last bytes: the datagram's size, or 0 */
static size_t seal(const struct protocol_key *key, uint8_t *out, size_t size) {
    return protocol_mac(key, out, size - PROTOCOL_MAC_SIZE, out + size - PROTOCOL_MAC_SIZE) ? size : 0;
}

size_t protocol_encode_hello(const struct protocol_key *key, const uint8_t nonce[PROTOCOL_NONCE_SIZE], double patience,
                             uint8_t out[PROTOCOL_HELLO_SIZE]) {
    put_header(out, PROTOCOL_HELLO, 0, 0);
    memcpy(out + 20, nonce, PROTOCOL_NONCE_SIZE);
    put_f64(out + 36, patience);
    return seal(key, out, PROTOCOL_HELLO_SIZE);
}

/* whether the n bytes at text are UTF-8 (no overlong forms, surrogates or code points past U+10FFFF) */
static int utf8(const uint8_t *text, size_t n) {
    for (size_t i = 0; i < n;) {
        const uint8_t c = text[i];
        const size_t more = c < 0x80 ? 0 : (c & 0xe0) == 0xc0 ? 1 : (c & 0xf0) == 0xe0 ? 2 : (c & 0xf8) == 0xf0 ? 3 : 9;
        if (more == 9 || more >= n - i) return 0; /* not a lead byte, or cut short */
        uint32_t point = more == 0 ? c : c & (0x3f >> more);
        for (size_t k = 1; k <= more; k++) {
            if ((text[i + k] & 0xc0) != 0x80) return 0;
            point = point << 6 | (text[i + k] & 0x3f);
        }
        static const uint32_t least[] = {0, 0x80, 0x800, 0x10000};
        if (point < least[more] || point > 0x10ffff || (point >= 0xd800 && point <= 0xdfff)) return 0;
        i += more + 1;
    }
    return 1;
}

int protocol_rig_fits(const char *rig) {
    const size_t n = strlen(rig);
    return n <= PROTOCOL_RIG_SIZE && utf8((const uint8_t *)rig, n);
}

size_t protocol_encode_welcome(const struct protocol_key *key, uint32_t session,
                               const uint8_t bridge_nonce[PROTOCOL_NONCE_SIZE],
                               const uint8_t testbed_nonce[PROTOCOL_NONCE_SIZE], const char *rig, double idle,
                               double clock, uint8_t out[PROTOCOL_WELCOME_SIZE]) {
    if (!protocol_rig_fits(rig)) return 0;
    put_header(out, PROTOCOL_WELCOME, session, 0);
    memcpy(out + 20, bridge_nonce, PROTOCOL_NONCE_SIZE);
    memcpy(out + 36, testbed_nonce, PROTOCOL_NONCE_SIZE);
    memset(out + 52, 0, PROTOCOL_RIG_SIZE);
    memcpy(out + 52, rig, strlen(rig));
    put_f64(out + 84, idle);
    put_f64(out + 92, clock);
    return seal(key, out, PROTOCOL_WELCOME_SIZE);
}

size_t protocol_encode_command(const struct protocol_key *session_key, uint32_t session,
                               const struct protocol_command *command, uint8_t out[PROTOCOL_COMMAND_SIZE]) {
    put_header(out, PROTOCOL_COMMAND, session, command->sequence);
    put_f64(out + 20, command->time);
    put_f64(out + 28, command->F_a);
    put_f64(out + 36, command->sent);
    return seal(session_key, out, PROTOCOL_COMMAND_SIZE);
}

size_t protocol_encode_state(const struct protocol_key *session_key, uint32_t session,
                             const struct protocol_state *state, uint8_t out[PROTOCOL_STATE_SIZE]) {
    put_header(out, PROTOCOL_STATE, session, state->sequence);
    put_f64(out + 20, state->time);
    put_f64(out + 28, state->x);
    put_f64(out + 36, state->theta);
    put_f64(out + 44, state->x_dot);
    put_f64(out + 52, state->theta_dot);
    put_u32(out + 60, state->flags);
    put_u32(out + 64, 0); /* reserved */
    return seal(session_key, out, PROTOCOL_STATE_SIZE);
}

/* the checks every decoder starts with: a well-formed header of the expected type, MACed by key;
 * the session (when the type has one to check) between the two */
static enum protocol_verdict check(const struct protocol_key *key, unsigned expected, int check_session,
                                   uint32_t session, const uint8_t *data, size_t size, struct protocol_header *header) {
    const enum protocol_fault fault = protocol_read_header(data, size, header);
    if (fault != PROTOCOL_HEADER_OK) return fault == PROTOCOL_OLD ? PROTOCOL_OLD_VERSION : PROTOCOL_MALFORMED;
    if (header->type != expected) return PROTOCOL_MALFORMED;
    if (check_session && header->session != session) return PROTOCOL_OTHER_SESSION;
    if (!protocol_verifies(key, data, size)) return PROTOCOL_BAD_MAC;
    return PROTOCOL_VALID;
}

static int duration(double seconds) {
    return isfinite(seconds) && seconds > 0.0 && seconds <= PROTOCOL_MAX_PATIENCE;
}

enum protocol_verdict protocol_decode_hello(const struct protocol_key *key, const uint8_t *data, size_t size,
                                            uint8_t nonce[PROTOCOL_NONCE_SIZE], double *patience) {
    struct protocol_header header;
    const enum protocol_verdict verdict = check(key, PROTOCOL_HELLO, 1, 0, data, size, &header);
    if (verdict != PROTOCOL_VALID) return verdict;
    if (header.sequence != 0) return PROTOCOL_MALFORMED;
    memcpy(nonce, data + 20, PROTOCOL_NONCE_SIZE);
    *patience = get_f64(data + 36);
    return duration(*patience) ? PROTOCOL_VALID : PROTOCOL_MALFORMED;
}

enum protocol_verdict protocol_decode_welcome(const struct protocol_key *key, const uint8_t *data,
                                              size_t size, uint32_t *session,
                                              uint8_t bridge_nonce[PROTOCOL_NONCE_SIZE],
                                              uint8_t testbed_nonce[PROTOCOL_NONCE_SIZE],
                                              char rig[PROTOCOL_RIG_SIZE + 1], double *idle, double *clock) {
    struct protocol_header header;
    const enum protocol_verdict verdict = check(key, PROTOCOL_WELCOME, 0, 0, data, size, &header);
    if (verdict != PROTOCOL_VALID) return verdict;
    if (header.sequence != 0 || header.session == 0) return PROTOCOL_MALFORMED; /* no session has the number 0 */
    *session = header.session;
    memcpy(bridge_nonce, data + 20, PROTOCOL_NONCE_SIZE);
    memcpy(testbed_nonce, data + 36, PROTOCOL_NONCE_SIZE);
    size_t n = PROTOCOL_RIG_SIZE;
    while (n > 0 && data[52 + n - 1] == 0) n--;
    memcpy(rig, data + 52, n);
    rig[n] = 0;
    *idle = get_f64(data + 84);
    *clock = get_f64(data + 92);
    return memchr(rig, 0, n) == NULL && utf8((const uint8_t *)rig, n) && duration(*idle) && isfinite(*clock)
               ? PROTOCOL_VALID
               : PROTOCOL_MALFORMED;
}

enum protocol_verdict protocol_decode_command(const struct protocol_key *session_key, uint32_t session,
                                              const uint8_t *data, size_t size, struct protocol_command *command) {
    struct protocol_header header;
    const enum protocol_verdict verdict = check(session_key, PROTOCOL_COMMAND, 1, session, data, size, &header);
    if (verdict != PROTOCOL_VALID) return verdict;
    command->sequence = header.sequence;
    command->time = get_f64(data + 20);
    command->F_a = get_f64(data + 28);
    command->sent = get_f64(data + 36);
    return isfinite(command->time) && isfinite(command->F_a) && isfinite(command->sent) ? PROTOCOL_VALID
                                                                                        : PROTOCOL_MALFORMED;
}

enum protocol_verdict protocol_decode_state(const struct protocol_key *session_key, uint32_t session,
                                            const uint8_t *data, size_t size, struct protocol_state *state) {
    struct protocol_header header;
    const enum protocol_verdict verdict = check(session_key, PROTOCOL_STATE, 1, session, data, size, &header);
    if (verdict != PROTOCOL_VALID) return verdict;
    state->sequence = header.sequence;
    state->time = get_f64(data + 20);
    state->x = get_f64(data + 28);
    state->theta = get_f64(data + 36);
    state->x_dot = get_f64(data + 44);
    state->theta_dot = get_f64(data + 52);
    state->flags = get_u32(data + 60);
    if (!(isfinite(state->time) && isfinite(state->x) && isfinite(state->theta) && isfinite(state->x_dot) &&
          isfinite(state->theta_dot)))
        return PROTOCOL_MALFORMED;
    return state->flags & ~PROTOCOL_KNOWN_FLAGS || get_u32(data + 64) ? PROTOCOL_MALFORMED : PROTOCOL_VALID;
}
