/*
 * An instance's FMU state (fmu_state.c): the model's state, in memory (Model.captured) or as its
 * text (Model.snapshot, read and written through STATE_REFERENCE), with the layer's own state, and
 * the serialized form of both.
 */
#ifndef FMU_STATE_H
#define FMU_STATE_H

#include <stddef.h>

#ifndef _WIN32
#pragma GCC visibility push(hidden)
#endif

/* The value reference of the model's FMU state (fmu_framework/model.py's STATE_REFERENCE): a
   String no modelDescription declares; an importer's use of it is refused. */
#define STATE_REFERENCE 4294967280u

#define SNAPSHOT_NUMBERS 4
typedef struct {
    unsigned magic;          /* SNAPSHOT_MAGIC while the snapshot is alive */
    int fmi;                 /* 2 or 3 */
    char model[64];          /* the model identifier */
    char token[64];          /* the GUID (FMI 2.0) or instantiation token (FMI 3.0) */
    int integers[SNAPSHOT_NUMBERS]; /* the layer's own state: its state machine's state and flags */
    double reals[SNAPSHOT_NUMBERS];  /* and its times [s] (start, stop, next step ...), by version */
    size_t size;             /* bytes of the model's text, without its NUL */
    char *text;              /* the model's state (Model.snapshot), NUL-terminated; NULL while only captured */
    void *captured;          /* or the model's state in memory (Model.captured), released by ``release`` */
    void (*release)(void *captured);
} Snapshot;
#define SNAPSHOT_MAGIC 0x47435354u

/* A new snapshot of this FMU's model (``modelIdentifier``) holding a copy of ``text`` and the layer's
   ``integers`` and ``reals`` (SNAPSHOT_NUMBERS each); NULL if there is no memory. */
Snapshot *snapshotNew(int fmi, const char *token, const int integers[], const double reals[], const char *text);
/* The same for a state the model captured in memory (its text made only if it is serialized):
   the snapshot owns ``captured`` and lets go of it with ``release``. */
Snapshot *snapshotCaptured(int fmi, const char *token, const int integers[], const double reals[], void *captured,
                           void (*release)(void *captured));
/* Give a captured snapshot its text (malloc'd, taken over): for serializing it. */
void snapshotTake(Snapshot *snapshot, char *text);
/* A captured snapshot's text, written by the model of ``calls`` the first time it is needed (to
   serialize it, or to set it into an instance that takes only text): NULL, or why it cannot be. */
struct ModelCalls;
const char *snapshotWritten(Snapshot *snapshot, struct ModelCalls *calls);
/* Why ``pointer`` is not a live snapshot of this FMU (FMI version ``fmi``, ``token``), or NULL. */
const char *snapshotProblem(const void *pointer, int fmi, const char *token);
void snapshotFree(Snapshot *snapshot);
/* The bytes of the serialized form (its layout: docs/importing.md, "FMU state"). */
size_t snapshotSerializedSize(const Snapshot *snapshot);
void snapshotSerialize(const Snapshot *snapshot, unsigned char *bytes);
/* A snapshot from ``size`` serialized bytes, into ``*snapshot``; NULL, or why the bytes are refused
   (not an FMU state, another format version, another FMI version, model or build, cut short,
   corrupted), with ``*snapshot`` untouched. */
const char *snapshotDeserialize(const unsigned char *bytes, size_t size, int fmi, const char *token,
                                Snapshot **snapshot);

#ifndef _WIN32
#pragma GCC visibility pop
#endif

#endif
