/*
 * An instance's FMU state: the snapshot that fmi2GetFMUstate (fmi3GetFMUState) makes and
 * fmi2SetFMUstate takes back, and its serialized form. Both FMI versions' layers keep theirs
 * alike; only the layer's own numbers in it differ by version.
 */
#include "fmu_state.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "layer_common.h"
#include "model_calls.h"


/* The serialized form: a header of HEADER_BYTES, the model's text, and a CRC-32 of all before it.
   Numbers are little-endian whatever the machine, so a state moves between machines. */
#define FORMAT_MAGIC "GCFMUSTA"
#define FORMAT_VERSION 1u
#define HEADER_BYTES (8 + 4 + 4 + 64 + 64 + 4 * SNAPSHOT_NUMBERS + 8 * SNAPSHOT_NUMBERS + 8)

static Snapshot *snapshotOf(int fmi, const char *token, const int integers[], const double reals[]) {
    Snapshot *snapshot = (Snapshot *)calloc(1, sizeof(Snapshot));
    if (!snapshot) return NULL;
    snapshot->magic = SNAPSHOT_MAGIC;
    snapshot->fmi = fmi;
    snprintf(snapshot->model, sizeof(snapshot->model), "%s", modelIdentifier);
    snprintf(snapshot->token, sizeof(snapshot->token), "%s", token);
    memcpy(snapshot->integers, integers, sizeof(snapshot->integers));
    memcpy(snapshot->reals, reals, sizeof(snapshot->reals));
    return snapshot;
}

Snapshot *snapshotNew(int fmi, const char *token, const int integers[], const double reals[], const char *text) {
    char *copy = copyString(text);
    Snapshot *snapshot = copy ? snapshotOf(fmi, token, integers, reals) : NULL;
    if (!snapshot) {
        free(copy);
        return NULL;
    }
    snapshotTake(snapshot, copy);
    return snapshot;
}

Snapshot *snapshotCaptured(int fmi, const char *token, const int integers[], const double reals[], void *captured,
                           void (*release)(void *captured)) {
    Snapshot *snapshot = snapshotOf(fmi, token, integers, reals);
    if (!snapshot) {
        release(captured);
        return NULL;
    }
    snapshot->captured = captured;
    snapshot->release = release;
    return snapshot;
}

void snapshotTake(Snapshot *snapshot, char *text) {
    free(snapshot->text);
    snapshot->text = text;
    snapshot->size = strlen(text);
}

const char *snapshotWritten(Snapshot *snapshot, struct ModelCalls *calls) {
    if (snapshot->text) return NULL;
    char *text = calls && snapshot->captured ? modelCapturedText(calls, snapshot->captured) : NULL;
    if (!text) return "the model could not write this FMU state as text";
    snapshotTake(snapshot, text);
    return NULL;
}

const char *snapshotProblem(const void *pointer, int fmi, const char *token) {
    static _Thread_local char problem[256]; /* one a thread: instances may be called from several at once */
    const Snapshot *snapshot = (const Snapshot *)pointer;
    if (!snapshot) return "the FMU state is NULL";
    if (snapshot->magic != SNAPSHOT_MAGIC) return "this is no live FMU state of this project's FMUs (freed, or never one)";
    if (snapshot->fmi != fmi || strcmp(snapshot->model, modelIdentifier) != 0 || strcmp(snapshot->token, token) != 0) {
        snprintf(problem, sizeof(problem), "the FMU state is of %s (FMI %d.0, %s), not of this %s (FMI %d.0, %s)",
                 snapshot->model, snapshot->fmi, snapshot->token, modelIdentifier, fmi, token);
        return problem;
    }
    return NULL;
}

void snapshotFree(Snapshot *snapshot) {
    if (!snapshot) return;
    snapshot->magic = 0;
    if (snapshot->captured) snapshot->release(snapshot->captured);
    free(snapshot->text);
    free(snapshot);
}

/* CRC-32 (ISO-HDLC, zlib's crc32: the reflected polynomial 0xEDB88320), eight bytes at a time
   ("slicing by 8"): TABLES[k][n] is the CRC register after the byte n and k zero bytes. The CRC
   is linear, so each entry is the XOR of its table's BASISk entries for the bits set in n: the
   tables are constants the compiler makes, with no code to fill them at run time. Bit by bit, the
   CRC of a state's 550 to 900 bytes cost 6 to 10 us, nearly all of a serialize and deserialize;
   this way 0.5 us. (BASISk[i] is TABLES[k][1 << i].) */
#define BASIS0 0x77073096u, 0xEE0E612Cu, 0x076DC419u, 0x0EDB8832u, 0x1DB71064u, 0x3B6E20C8u, 0x76DC4190u, 0xEDB88320u
#define BASIS1 0x191B3141u, 0x32366282u, 0x646CC504u, 0xC8D98A08u, 0x4AC21251u, 0x958424A2u, 0xF0794F05u, 0x3B83984Bu
#define BASIS2 0x01C26A37u, 0x0384D46Eu, 0x0709A8DCu, 0x0E1351B8u, 0x1C26A370u, 0x384D46E0u, 0x709A8DC0u, 0xE1351B80u
#define BASIS3 0xB8BC6765u, 0xAA09C88Bu, 0x8F629757u, 0xC5B428EFu, 0x5019579Fu, 0xA032AF3Eu, 0x9B14583Du, 0xED59B63Bu
#define BASIS4 0x3D6029B0u, 0x7AC05360u, 0xF580A6C0u, 0x30704BC1u, 0x60E09782u, 0xC1C12F04u, 0x58F35849u, 0xB1E6B092u
#define BASIS5 0xCB5CD3A5u, 0x4DC8A10Bu, 0x9B914216u, 0xEC53826Du, 0x03D6029Bu, 0x07AC0536u, 0x0F580A6Cu, 0x1EB014D8u
#define BASIS6 0xA6770BB4u, 0x979F1129u, 0xF44F2413u, 0x33EF4E67u, 0x67DE9CCEu, 0xCFBD399Cu, 0x440B7579u, 0x8816EAF2u
#define BASIS7 0xCCAA009Eu, 0x4225077Du, 0x844A0EFAu, 0xD3E51BB5u, 0x7CBB312Bu, 0xF9766256u, 0x299DC2EDu, 0x533B85DAu
#define CRC_BIT(n, i, value) ((((n) >> (i)) & 1u) ? (value) : 0u)
#define CRC_ENTRY(n, b0, b1, b2, b3, b4, b5, b6, b7)                                            \
    (CRC_BIT(n, 0, b0) ^ CRC_BIT(n, 1, b1) ^ CRC_BIT(n, 2, b2) ^ CRC_BIT(n, 3, b3) ^             \
     CRC_BIT(n, 4, b4) ^ CRC_BIT(n, 5, b5) ^ CRC_BIT(n, 6, b6) ^ CRC_BIT(n, 7, b7))
#define CRC_4(n, ...) CRC_ENTRY(n, __VA_ARGS__), CRC_ENTRY(n + 1, __VA_ARGS__), CRC_ENTRY(n + 2, __VA_ARGS__), \
    CRC_ENTRY(n + 3, __VA_ARGS__)
#define CRC_16(n, ...) CRC_4(n, __VA_ARGS__), CRC_4(n + 4, __VA_ARGS__), CRC_4(n + 8, __VA_ARGS__), \
    CRC_4(n + 12, __VA_ARGS__)
#define CRC_64(n, ...) CRC_16(n, __VA_ARGS__), CRC_16(n + 16, __VA_ARGS__), CRC_16(n + 32, __VA_ARGS__), \
    CRC_16(n + 48, __VA_ARGS__)
#define CRC_TABLE(...) {CRC_64(0u, __VA_ARGS__), CRC_64(64u, __VA_ARGS__), CRC_64(128u, __VA_ARGS__), \
    CRC_64(192u, __VA_ARGS__)}
static const uint32_t TABLES[8][256] = {CRC_TABLE(BASIS0), CRC_TABLE(BASIS1), CRC_TABLE(BASIS2), CRC_TABLE(BASIS3),
                                        CRC_TABLE(BASIS4), CRC_TABLE(BASIS5), CRC_TABLE(BASIS6), CRC_TABLE(BASIS7)};

static uint32_t littleEndian32(const unsigned char *p) {
    return p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static unsigned long crc32Of(const unsigned char *bytes, size_t size) {
    uint32_t crc = 0xFFFFFFFFu;
    for (; size >= 8; bytes += 8, size -= 8) {
        uint32_t low = crc ^ littleEndian32(bytes), high = littleEndian32(bytes + 4);
        crc = TABLES[7][low & 0xFFu] ^ TABLES[6][low >> 8 & 0xFFu] ^ TABLES[5][low >> 16 & 0xFFu] ^
              TABLES[4][low >> 24] ^ TABLES[3][high & 0xFFu] ^ TABLES[2][high >> 8 & 0xFFu] ^
              TABLES[1][high >> 16 & 0xFFu] ^ TABLES[0][high >> 24];
    }
    for (; size > 0; bytes++, size--) crc = (crc >> 8) ^ TABLES[0][(crc ^ *bytes) & 0xFFu];
    return crc ^ 0xFFFFFFFFu;
}

static void put(unsigned char **p, unsigned long long value, int bytes) {
    for (int i = 0; i < bytes; i++) *(*p)++ = (unsigned char)(value >> (8 * i));
}

static unsigned long long get(const unsigned char **p, int bytes) {
    unsigned long long value = 0;
    for (int i = 0; i < bytes; i++) value |= (unsigned long long)*(*p)++ << (8 * i);
    return value;
}

static unsigned long long bitsOf(double value) {
    unsigned long long bits;
    memcpy(&bits, &value, sizeof(bits));
    return bits;
}

size_t snapshotSerializedSize(const Snapshot *snapshot) { return HEADER_BYTES + snapshot->size + 4; }

void snapshotSerialize(const Snapshot *snapshot, unsigned char *bytes) {
    unsigned char *p = bytes;
    memcpy(p, FORMAT_MAGIC, 8);
    p += 8;
    put(&p, FORMAT_VERSION, 4);
    put(&p, (unsigned)snapshot->fmi, 4);
    memset(p, 0, 128);
    memcpy(p, snapshot->model, strlen(snapshot->model));
    memcpy(p + 64, snapshot->token, strlen(snapshot->token));
    p += 128;
    for (int i = 0; i < SNAPSHOT_NUMBERS; i++) put(&p, (unsigned)snapshot->integers[i], 4);
    for (int i = 0; i < SNAPSHOT_NUMBERS; i++) put(&p, bitsOf(snapshot->reals[i]), 8);
    put(&p, snapshot->size, 8);
    memcpy(p, snapshot->text, snapshot->size);
    p += snapshot->size;
    put(&p, crc32Of(bytes, (size_t)(p - bytes)), 4);
}

const char *snapshotDeserialize(const unsigned char *bytes, size_t size, int fmi, const char *token,
                                Snapshot **snapshot) {
    static _Thread_local char problem[512]; /* one a thread: instances may be called from several at once */
    if (size < 8 || memcmp(bytes, FORMAT_MAGIC, 8) != 0)
        return "these bytes are no serialized FMU state of this project's FMUs (they do not begin with "
               "\"" FORMAT_MAGIC "\")";
    if (size < HEADER_BYTES + 4) {
        snprintf(problem, sizeof(problem), "the serialized FMU state is cut short: %zu bytes, fewer than its header",
                 size);
        return problem;
    }
    const unsigned char *p = bytes + 8;
    unsigned long long version = get(&p, 4), from = get(&p, 4);
    if (version != FORMAT_VERSION) {
        snprintf(problem, sizeof(problem), "the serialized FMU state has format version %llu; this FMU reads version %u",
                 version, FORMAT_VERSION);
        return problem;
    }
    char model[65] = "", theirs[65] = "";
    memcpy(model, p, 64);
    memcpy(theirs, p + 64, 64);
    p += 128;
    int integers[SNAPSHOT_NUMBERS];
    double reals[SNAPSHOT_NUMBERS];
    for (int i = 0; i < SNAPSHOT_NUMBERS; i++) integers[i] = (int)(unsigned)get(&p, 4);
    for (int i = 0; i < SNAPSHOT_NUMBERS; i++) {
        unsigned long long bits = get(&p, 8);
        memcpy(&reals[i], &bits, sizeof(reals[i]));
    }
    unsigned long long length = get(&p, 8);
    if (length > size - HEADER_BYTES - 4 || HEADER_BYTES + length + 4 != size) {
        snprintf(problem, sizeof(problem), "the serialized FMU state is cut short or too long: %zu bytes, where its "
                 "header says %llu", size, (unsigned long long)HEADER_BYTES + length + 4);
        return problem;
    }
    const unsigned char *end = bytes + HEADER_BYTES + length;
    if (crc32Of(bytes, HEADER_BYTES + (size_t)length) != get(&end, 4))
        return "the serialized FMU state is corrupted: its checksum (CRC-32) does not match its bytes";
    if (from != (unsigned long long)fmi) {
        snprintf(problem, sizeof(problem), "the serialized FMU state is of an FMI %llu.0 FMU (%s); this is the FMI %d.0 "
                 "%s", from, model, fmi, modelIdentifier);
        return problem;
    }
    if (strcmp(model, modelIdentifier) != 0) {
        snprintf(problem, sizeof(problem), "the serialized FMU state is of %s, not of %s", model, modelIdentifier);
        return problem;
    }
    if (strcmp(theirs, token) != 0) {
        snprintf(problem, sizeof(problem), "the serialized FMU state is of another build of %s (%s, this one is %s)",
                 model, theirs, token);
        return problem;
    }
    char *text = (char *)malloc((size_t)length + 1);
    if (!text) return "no memory for the FMU state";
    memcpy(text, bytes + HEADER_BYTES, (size_t)length);
    text[length] = '\0';
    Snapshot *made = snapshotOf(fmi, token, integers, reals);
    if (!made) {
        free(text);
        return "no memory for the FMU state";
    }
    snapshotTake(made, text); /* the text read, not a copy of it */
    *snapshot = made;
    return NULL;
}
