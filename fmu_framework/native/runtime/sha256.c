/*
 * SHA-256 as FIPS 180-4 defines it (section 6.2): the message is padded with a one bit, zeros
 * and its length in bits as a 64-bit big-endian number to a multiple of 512 bits, and each
 * 512-bit block is compressed into the eight-word hash.
 *
 * On an x86 processor with the SHA extensions (Intel since Goldmont and Ice Lake, AMD since Zen)
 * the blocks are compressed with them, about seven times as fast: a self-contained FMU hashes
 * its 11 MB of packed files at every first instantiation in a process.
 */
#include "sha256.h"

#include <string.h>

#if (defined(__x86_64__) || defined(__i386__)) && !defined(SHA256_PORTABLE) /* the tests build both */
#include <cpuid.h>
#include <immintrin.h>
#define SHA256_X86 1
#endif

/* The first 32 bits of the fractional parts of the cube roots of the first 64 primes (4.2.2). */
static const uint32_t K[64] = {
    0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4, 0xab1c5ed5,
    0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe, 0x9bdc06a7, 0xc19bf174,
    0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f, 0x4a7484aa, 0x5cb0a9dc, 0x76f988da,
    0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7, 0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967,
    0x27b70a85, 0x2e1b2138, 0x4d2c6dfc, 0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85,
    0xa2bfe8a1, 0xa81a664b, 0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070,
    0x19a4c116, 0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
    0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7, 0xc67178f2,
};

/* The first 32 bits of the fractional parts of the square roots of the first 8 primes (5.3.3). */
static const uint32_t H0[8] = {
    0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a, 0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19,
};

static uint32_t rotr(uint32_t x, unsigned n) {
    return (x >> n) | (x << (32 - n));
}

/* The hash computation of one block (6.2.2). */
static void compress(uint32_t state[8], const unsigned char block[64]) {
    uint32_t w[64];
    for (int t = 0; t < 16; t++)
        w[t] = (uint32_t)block[4 * t] << 24 | (uint32_t)block[4 * t + 1] << 16 | (uint32_t)block[4 * t + 2] << 8 |
               (uint32_t)block[4 * t + 3];
    for (int t = 16; t < 64; t++) {
        uint32_t s0 = rotr(w[t - 15], 7) ^ rotr(w[t - 15], 18) ^ (w[t - 15] >> 3);
        uint32_t s1 = rotr(w[t - 2], 17) ^ rotr(w[t - 2], 19) ^ (w[t - 2] >> 10);
        w[t] = w[t - 16] + s0 + w[t - 7] + s1;
    }
    uint32_t a = state[0], b = state[1], c = state[2], d = state[3];
    uint32_t e = state[4], f = state[5], g = state[6], h = state[7];
    for (int t = 0; t < 64; t++) {
        uint32_t t1 = h + (rotr(e, 6) ^ rotr(e, 11) ^ rotr(e, 25)) + ((e & f) ^ (~e & g)) + K[t] + w[t];
        uint32_t t2 = (rotr(a, 2) ^ rotr(a, 13) ^ rotr(a, 22)) + ((a & b) ^ (a & c) ^ (b & c));
        h = g;
        g = f;
        f = e;
        e = d + t1;
        d = c;
        c = b;
        b = a;
        a = t1 + t2;
    }
    state[0] += a;
    state[1] += b;
    state[2] += c;
    state[3] += d;
    state[4] += e;
    state[5] += f;
    state[6] += g;
    state[7] += h;
}

#ifdef SHA256_X86
/* Whether the processor has the SHA extensions and the SSSE3 and SSE4.1 the rounds use beside them. */
static int hasShaExtensions(void) {
    unsigned a, b, c, d;
    if (!__get_cpuid(1, &a, &b, &c, &d) || !(c & bit_SSSE3) || !(c & bit_SSE4_1)) return 0;
    return __get_cpuid_count(7, 0, &a, &b, &c, &d) && (b & bit_SHA);
}

/* ``blocks`` blocks of 64 bytes compressed with SHA256RNDS2, SHA256MSG1 and SHA256MSG2. The
   instructions keep the state as the words ABEF and CDGH, and take a message word plus its
   round constant, four rounds to a vector. */
__attribute__((target("sha,ssse3,sse4.1")))
static void compressWithShaExtensions(uint32_t state[8], const unsigned char *data, size_t blocks) {
    const __m128i bigEndian = _mm_set_epi64x(0x0c0d0e0f08090a0bULL, 0x0405060700010203ULL);
    __m128i dcba = _mm_shuffle_epi32(_mm_loadu_si128((const __m128i *)&state[0]), 0xB1); /* CDAB */
    __m128i efgh = _mm_shuffle_epi32(_mm_loadu_si128((const __m128i *)&state[4]), 0x1B); /* EFGH */
    __m128i abef = _mm_alignr_epi8(dcba, efgh, 8);
    __m128i cdgh = _mm_blend_epi16(efgh, dcba, 0xF0);
    for (; blocks > 0; blocks--, data += 64) {
        __m128i savedAbef = abef, savedCdgh = cdgh, w[4];
        for (int i = 0; i < 4; i++)
            w[i] = _mm_shuffle_epi8(_mm_loadu_si128((const __m128i *)(data + 16 * i)), bigEndian);
        for (int group = 0; group < 16; group++) {
            __m128i message = _mm_add_epi32(w[group & 3], _mm_loadu_si128((const __m128i *)&K[4 * group]));
            cdgh = _mm_sha256rnds2_epu32(cdgh, abef, message);
            abef = _mm_sha256rnds2_epu32(abef, cdgh, _mm_shuffle_epi32(message, 0x0E));
            if (group < 12) { /* the words of group + 4, in the slot of the words just used */
                __m128i minus7 = _mm_alignr_epi8(w[(group + 3) & 3], w[(group + 2) & 3], 4);
                __m128i partial = _mm_add_epi32(_mm_sha256msg1_epu32(w[group & 3], w[(group + 1) & 3]), minus7);
                w[group & 3] = _mm_sha256msg2_epu32(partial, w[(group + 3) & 3]);
            }
        }
        abef = _mm_add_epi32(abef, savedAbef);
        cdgh = _mm_add_epi32(cdgh, savedCdgh);
    }
    __m128i feba = _mm_shuffle_epi32(abef, 0x1B);
    __m128i dchg = _mm_shuffle_epi32(cdgh, 0xB1);
    _mm_storeu_si128((__m128i *)&state[0], _mm_blend_epi16(feba, dchg, 0xF0)); /* DCBA: A in word 0 */
    _mm_storeu_si128((__m128i *)&state[4], _mm_alignr_epi8(dchg, feba, 8));  /* HGFE: E in word 4 */
}
#endif

/* ``blocks`` blocks of 64 bytes at ``data`` compressed into ``state``. */
static void compressBlocks(uint32_t state[8], const unsigned char *data, size_t blocks) {
#ifdef SHA256_X86
    if (hasShaExtensions()) {
        compressWithShaExtensions(state, data, blocks);
        return;
    }
#endif
    for (; blocks > 0; blocks--, data += 64) compress(state, data);
}

void sha256Start(Sha256 *context) {
    memcpy(context->state, H0, sizeof(H0));
    context->length = 0;
    context->used = 0;
}

void sha256Add(Sha256 *context, const void *data, size_t size) {
    const unsigned char *bytes = data;
    context->length += size;
    while (size > 0) {
        if (context->used == 0 && size >= sizeof(context->block)) { /* whole blocks straight from the data */
            size_t blocks = size / sizeof(context->block);
            compressBlocks(context->state, bytes, blocks);
            bytes += blocks * sizeof(context->block);
            size -= blocks * sizeof(context->block);
            continue;
        }
        size_t take = sizeof(context->block) - context->used;
        if (take > size) take = size;
        memcpy(context->block + context->used, bytes, take);
        context->used += take;
        bytes += take;
        size -= take;
        if (context->used == sizeof(context->block)) {
            compressBlocks(context->state, context->block, 1);
            context->used = 0;
        }
    }
}

void sha256Finish(Sha256 *context, unsigned char digest[SHA256_BYTES]) {
    uint64_t bits = context->length * 8; /* before the padding adds to the length */
    unsigned char padding[72] = {0x80};
    /* a one bit and zeros up to 56 bytes of a block (a block more where fewer than 9 bytes are
       left), then the length */
    size_t zeros = (context->used < 56 ? 56 : 120) - context->used;
    for (int i = 0; i < 8; i++) padding[zeros + i] = (unsigned char)(bits >> (56 - 8 * i));
    sha256Add(context, padding, zeros + 8);
    for (int i = 0; i < 8; i++) {
        digest[4 * i] = (unsigned char)(context->state[i] >> 24);
        digest[4 * i + 1] = (unsigned char)(context->state[i] >> 16);
        digest[4 * i + 2] = (unsigned char)(context->state[i] >> 8);
        digest[4 * i + 3] = (unsigned char)context->state[i];
    }
}

void sha256Hex(const unsigned char digest[SHA256_BYTES], char hex[2 * SHA256_BYTES + 1]) {
    static const char digits[] = "0123456789abcdef";
    for (int i = 0; i < SHA256_BYTES; i++) {
        hex[2 * i] = digits[digest[i] >> 4];
        hex[2 * i + 1] = digits[digest[i] & 15];
    }
    hex[2 * SHA256_BYTES] = '\0';
}
