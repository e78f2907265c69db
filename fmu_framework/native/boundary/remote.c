/*
 * The separate-process modes' common part (remote.h): remote2.c and remote3.c keep only what
 * differs between FMI 2.0 and 3.0, their functions' signatures.
 */
#include "remote.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void remoteSay(RemoteEnd *end, int status, const char *function, const char *text) {
    char line[2 * MAX_MESSAGE];
    snprintf(line, sizeof(line), "%s '%s': %s: %s", modelIdentifier, end->instanceName, function, text);
    end->relay(end, status, status == STATUS_FATAL ? "logStatusFatal" : "logStatusError", line);
}

int remoteCall(RemoteEnd *end, int function, const char *name) {
    const char *death = NULL;
    int status = channelCall(end->channel, function, end->relay, end, &death);
    if (status >= 0) return status;
    char text[2 * CHANNEL_TEXT + 1024];
    snprintf(text, sizeof(text), "%s; the instance is lost: free it (%s) and instantiate the FMU anew", death,
             end->freeFunction);
    remoteSay(end, STATUS_FATAL, name, text);
    return STATUS_FATAL;
}

int remoteTooLarge(RemoteEnd *end, const char *function, size_t count) {
    char text[256];
    snprintf(text, sizeof(text), "%zu values do not fit the %u bytes a call to a worker process carries", count,
             (unsigned)CHANNEL_DATA);
    remoteSay(end, STATUS_ERROR, function, text);
    return STATUS_ERROR;
}

int remoteOpen(RemoteEnd *end, const char *function, const char *texts[3]) {
    char error[MAX_MESSAGE] = "", worker[MAX_PATH_BYTES + 64], library[MAX_PATH_BYTES + 64];
    double timeout = channelTimeout(error, sizeof(error));
    if (timeout >= 0 && workerPaths(worker, library, sizeof(worker), error, sizeof(error)))
        end->channel = channelOpen(worker, library, timeout, error, sizeof(error));
    Shared *s = end->channel ? channelShared(end->channel) : NULL;
    size_t at = 0;
    for (int i = 0; s && !error[0] && i < 3; i++)
        if (!channelPutText(s, &at, texts[i], &s->integers[i]))
            snprintf(error, sizeof(error), "its arguments do not fit the %u bytes a call carries",
                     (unsigned)CHANNEL_DATA);
    if (s && !error[0]) return 1;
    char text[2 * MAX_MESSAGE];
    snprintf(text, sizeof(text), "cannot run in a worker process of its own: %s", error);
    remoteSay(end, STATUS_ERROR, function, text);
    return 0;
}

void remoteWhereFrom(RemoteEnd *end) {
    snprintf(end->where, sizeof(end->where), "a worker process of its own (pid %d): %.*s", channelPid(end->channel),
             (int)(sizeof(end->where) - 64), (const char *)channelShared(end->channel)->data);
}

void remoteRelease(RemoteEnd *end, int now) {
    channelClose(end->channel, now);
    free(end->instanceName);
    free(end);
}

int remotePutStrings(Shared *shared, size_t *at, const char *const values[], size_t count) {
    for (size_t i = 0; i < count; i++) {
        const char *text = values[i] ? values[i] : "";
        size_t n = strlen(text) + 1;
        char *piece = (char *)channelNext(shared, at, n);
        if (!piece) return 0;
        memcpy(piece, text, n);
    }
    return 1;
}

int remoteTakeStrings(Shared *shared, size_t *at, const char *values[], size_t count) {
    for (size_t i = 0; i < count; i++) {
        const char *text = (const char *)channelNext(shared, at, 0);
        size_t room = text ? CHANNEL_DATA - *at : 0, n = 0;
        while (n < room && text[n]) n++;
        if (n == room) return 0;
        values[i] = text;
        *at += n + 1;
    }
    return 1;
}

int remoteAnswerStrings(Shared *shared, size_t at, const char *const values[], size_t count, uint64_t *start,
                        int status) {
    *start = at;
    if (status >= STATUS_ERROR || remotePutStrings(shared, &at, values, count)) return status;
    channelLog(shared, STATUS_ERROR, "logStatusError", "the strings asked for do not fit the shared memory of the "
               "worker process");
    return STATUS_ERROR;
}

int remoteUnloadable(Shared *shared, const char *name, const char *function, const char *problem) {
    char text[2 * MAX_MESSAGE];
    snprintf(text, sizeof(text), "%s '%s': %s: in its worker process (pid %d): cannot load the Python FMU library: %s",
             modelIdentifier, name ? name : "", function, (int)shared->pid, problem);
    channelLog(shared, STATUS_ERROR, "logStatusError", text);
    return STATUS_ERROR;
}

void remoteTellWhere(Shared *shared) { snprintf((char *)shared->data, 1024 + MAX_PATH_BYTES, "%s", python); }
