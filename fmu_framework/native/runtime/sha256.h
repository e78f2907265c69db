/*
 * SHA-256 (FIPS 180-4, section 6.2) in portable C99 with no dependencies (sha256.c), for the
 * check of a self-contained FMU's packed runtime against the digests its build recorded
 * (manifest.c). Not for secrets: it neither clears its state nor runs in constant time.
 */
#ifndef SHA256_H
#define SHA256_H

#include <stddef.h>
#include <stdint.h>

#ifndef _WIN32
#pragma GCC visibility push(hidden)
#endif

#define SHA256_BYTES 32

/* A digest being computed: the eight words of the hash, the message's length in bytes so far,
   and the bytes of the block not yet compressed. */
typedef struct {
    uint32_t state[8];
    uint64_t length;
    unsigned char block[64];
    size_t used;
} Sha256;

/* Starts ``context`` with the initial hash value H(0). */
void sha256Start(Sha256 *context);

/* Adds ``size`` bytes of ``data`` to the message; any split of a message gives the same digest. */
void sha256Add(Sha256 *context, const void *data, size_t size);

/* Pads the message, and writes its digest into ``digest``; ``context`` is then spent. */
void sha256Finish(Sha256 *context, unsigned char digest[SHA256_BYTES]);

/* Writes ``digest`` as 64 lower-case hexadecimal digits and a NUL into ``hex``. */
void sha256Hex(const unsigned char digest[SHA256_BYTES], char hex[2 * SHA256_BYTES + 1]);

#ifndef _WIN32
#pragma GCC visibility pop
#endif

#endif
