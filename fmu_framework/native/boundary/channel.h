/*
 * The process boundary (channel.c): one instance's calls carried to a worker process of its own
 * (worker.c) through shared memory, and its answers and log messages carried back.
 *
 * One call at a time: the host writes a call into the shared page and bumps ``request``; the
 * worker serves it and bumps ``response``, either with the answer or with a log message the
 * model wrote meanwhile, which the host hands to its logger on the calling thread and
 * acknowledges before the worker goes on. Each side waits for the other's counter by spinning
 * briefly, then sleeping on it (a futex on Linux, an event on Windows). The layout of a call's
 * arguments is the caller's (remote2.c, remote3.c): both sides take the same sequence of
 * ``channelNext`` pieces from ``data``.
 */
#ifndef CHANNEL_H
#define CHANNEL_H

#include <stddef.h>
#include <stdint.h>

#ifndef _WIN32
#pragma GCC visibility push(hidden)
#endif

/* The environment variables an importer sets (docs/importing.md, "A process of its own"). */
#define SEPARATE_VARIABLE "GANTRY_CRANE_FMUS_SEPARATE_PROCESS"
#define TIMEOUT_VARIABLE "GANTRY_CRANE_FMUS_CALL_TIMEOUT"
/* The worker program beside the layer (binaries/<platform>/). */
#ifdef _WIN32
#define WORKER_NAME "gantry-crane-fmus-worker.exe"
#else
#define WORKER_NAME "gantry-crane-fmus-worker"
#endif
/* The layer's function that a worker runs (exported: the worker finds it by name). */
#define SERVE_SYMBOL "gantryCraneFmusServe"

#define CHANNEL_BYTES (4u << 20) /* the shared memory of one instance; pages are taken as touched */
#define CHANNEL_TEXT 8192        /* bytes of a log message, of its category and of the last words */

/* What the host asks (``kind`` of a request) and what the worker answers (of a response). */
enum { ASK_CALL = 1, ASK_CONTINUE = 2, ASK_END = 3 };
enum { ANSWER_DONE = 1, ANSWER_LOG = 2 };

typedef struct {
    volatile uint32_t request;      /* bumped by the host for each message to the worker */
    volatile uint32_t response;     /* bumped by the worker for each message to the host */
    volatile uint32_t hostSleeps;   /* a side sleeps on the other's counter: wake it */
    volatile uint32_t workerSleeps;
    int32_t kind;                   /* ASK_* or ANSWER_* */
    int32_t function;               /* which call (remote2.c, remote3.c) */
    int32_t status;                 /* the answer's or the log message's status */
    int32_t pid;                    /* the worker's, written once it runs */
    uint64_t integers[16];          /* a call's scalar arguments and results */
    double reals[8];
    char category[256];             /* a log message */
    char text[CHANNEL_TEXT];
    char lastWords[CHANNEL_TEXT];   /* why the worker could not serve, when it could say so */
    char library[4096];             /* the layer library the worker serves (UTF-8), from the host */
    uint64_t align;
    unsigned char data[];           /* a call's arrays and strings */
} Shared;

#define CHANNEL_DATA (CHANNEL_BYTES - offsetof(Shared, data)) /* bytes of ``data`` */

/* A piece of ``data``: ``*at`` is where the next one starts (8-byte aligned); NULL, and no
   piece, once ``bytes`` would not fit. */
void *channelNext(Shared *shared, size_t *at, size_t bytes);

/* A string (NULL allowed) as a piece: its length + 1 (0 for NULL) goes into ``*length``; 0 if it
   does not fit. The other side takes it back with that length (NULL for 0). */
int channelPutText(Shared *shared, size_t *at, const char *text, uint64_t *length);
const char *channelTakeText(Shared *shared, size_t *at, uint64_t length);

/* --- the host's side --- */

typedef struct Channel Channel;
/* Receives a log message of the worker's model during a call, on the calling thread. */
typedef void Relay(void *context, int status, const char *category, const char *message);

/* Starts the worker program ``worker`` serving the layer library ``library`` (both absolute
   paths) with a channel of its own; NULL and why in ``error`` if it cannot. ``timeout`` [s]
   bounds every call (0: none). */
Channel *channelOpen(const char *worker, const char *library, double timeout, char *error, size_t size);
Shared *channelShared(Channel *channel);
int channelPid(const Channel *channel);
/* Sends the call written into the shared page (``function``, arguments) and waits for its
   answer, relaying log messages; returns the answer's status, or -1 when the worker is gone
   (it died, or did not answer within the timeout and was killed): ``*death`` then says how and
   what it said last, and every later call returns -1 at once. */
int channelCall(Channel *channel, int function, Relay *relay, void *context, const char **death);
/* Ends the worker (asked to end, then killed if it does not within 5 s, or killed at once if
   ``now``), reaps it and releases the channel. */
void channelClose(Channel *channel, int now);
/* Reads SEPARATE_VARIABLE, else the FMU's default in ``resources`` (the folder, ending in a
   separator): 1 for a worker process, 0 for the host's; -1 and why in ``error`` for a value of
   the variable that is neither. */
int channelWanted(const char *resources, char *error, size_t size);
/* TIMEOUT_VARIABLE [s], 0 if unset; -1 and why in ``error`` for a value that is no number > 0. */
double channelTimeout(char *error, size_t size);

/* --- the worker's side --- */

/* What the host hands a worker beside the shared page: Linux, the lifeline (a pipe's read end,
   which reads end-of-file once the host is gone); Windows, the host's process and the two events. */
typedef struct {
    intptr_t lifeline;
    intptr_t toWorker, toHost;
} Handles;
/* Serves ``shared`` until the host ends it: ``dispatch`` serves each call (the shared page and
   ``context``) and returns its status. Returns the worker's exit status. */
typedef int Dispatch(Shared *shared, void *context);
int channelServe(Shared *shared, const Handles *handles, Dispatch *dispatch, void *context);
/* During a call: hands a log message to the host and waits until it has taken it. Outside a
   call (a thread of the model's own) the message goes to the worker's standard error. */
void channelLog(Shared *shared, int status, const char *category, const char *message);
/* The layer's function a worker runs (SERVE_SYMBOL). */
typedef int Serve(Shared *shared, const Handles *handles);

#ifndef _WIN32
#pragma GCC visibility pop
#endif

#endif
