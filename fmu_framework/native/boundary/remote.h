/*
 * What the separate-process modes of both FMI versions share (remote.c): an instance's end of
 * its channel, the messages its calls may end with, and strings in the shared page. The FMI
 * status numbers are the same in both versions (OK 0 ... Fatal 4), and so are these.
 */
#ifndef REMOTE_H
#define REMOTE_H

#include <stddef.h>

#include "../layers/layer_common.h"
#include "channel.h"

#ifndef _WIN32
#pragma GCC visibility push(hidden)
#endif

#define STATUS_ERROR 3
#define STATUS_FATAL 4

/* The host's end of one instance's channel; each version's Remote begins with it. */
typedef struct {
    Channel *channel;
    Relay *relay;               /* hands a message of the worker to the layer's logger */
    const char *freeFunction;   /* "fmi2FreeInstance" or "fmi3FreeInstance", for the messages */
    char *instanceName;
    char where[MAX_PATH_BYTES + 512];
} RemoteEnd;

/* Starts the worker of an instance of this FMU (``function``: the instantiation, for messages)
   and puts the three texts of its instantiation into the page (integers[0..2] their lengths);
   1, or 0 after logging why not at STATUS_ERROR. */
int remoteOpen(RemoteEnd *end, const char *function, const char *texts[3]);
/* Sends a call and returns its status; a worker that is gone makes it STATUS_FATAL, with a
   message that says how it went and what to do. */
int remoteCall(RemoteEnd *end, int function, const char *name);
/* Logs "<model> '<instance>': <function>: <text>" at ``status``. */
void remoteSay(RemoteEnd *end, int status, const char *function, const char *text);
/* Logs that ``count`` values do not fit the page and returns STATUS_ERROR. */
int remoteTooLarge(RemoteEnd *end, const char *function, size_t count);
/* After a successful instantiation: what its "runs in" message says ("a worker process ..."). */
void remoteWhereFrom(RemoteEnd *end);
/* Ends the worker (now, or asked) and frees ``end`` with its name. */
void remoteRelease(RemoteEnd *end, int now);

/* Strings as pieces of the page, one after another (a NULL one as empty): 0 if they do not fit. */
int remotePutStrings(Shared *shared, size_t *at, const char *const values[], size_t count);
/* Takes them back: ``values[i]`` point into the page; 0 if one does not end within it (the worker
   side's are its host's, the host's side's a worker's that may have scribbled on the page). */
int remoteTakeStrings(Shared *shared, size_t *at, const char *values[], size_t count);
/* The worker's answer of a getter of strings: ``values`` put after ``at``, where they start in
   ``*start``; STATUS_ERROR (logged) if they do not fit, else ``status``. */
int remoteAnswerStrings(Shared *shared, size_t at, const char *const values[], size_t count, uint64_t *start,
                        int status);
/* The worker's instantiation: its error if the Python FMU library cannot be loaded (``problem``),
   logged as the layer would; and afterwards the text of where it runs, for the host. */
int remoteUnloadable(Shared *shared, const char *name, const char *function, const char *problem);
void remoteTellWhere(Shared *shared);

#ifndef _WIN32
#pragma GCC visibility pop
#endif

#endif
