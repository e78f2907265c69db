/*
 * The worker program of the separate-process mode (binaries/<platform>/gantry-crane-fmus-worker):
 * started by an FMU's layer for one instance (channel.c), it loads that same layer library, which
 * brings up the FMU's Python in this process as it would in the host's, and serves the instance's
 * calls until the host ends them.
 *
 * What it is handed: Linux, the shared page as descriptor 3 and its lifeline as 4; Windows, the
 * handles of the mapping, the host's process and the two events on its command line. The path
 * of the layer library is in the shared page. A worker that cannot start says why in the page's
 * ``lastWords``, which the host reports, and exits with status 3.
 */
#include "channel.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#else
#include <dirent.h>
#include <dlfcn.h>
#include <sys/mman.h>
#include <unistd.h>
#endif

static int refuse(Shared *shared, const char *what, const char *detail) {
    snprintf(shared->lastWords, sizeof(shared->lastWords), "the worker cannot serve %s: %s: %s", shared->library, what,
             detail ? detail : "(no reason given)");
    return 3;
}

#ifdef _WIN32
int main(int argc, char **argv) {
    if (argc != 5) return 2;
    Handles handles;
    HANDLE mapping = (HANDLE)(uintptr_t)_strtoui64(argv[1], NULL, 10);
    handles.lifeline = (intptr_t)_strtoui64(argv[2], NULL, 10);
    handles.toWorker = (intptr_t)_strtoui64(argv[3], NULL, 10);
    handles.toHost = (intptr_t)_strtoui64(argv[4], NULL, 10);
    Shared *shared = (Shared *)MapViewOfFile(mapping, FILE_MAP_ALL_ACCESS, 0, 0, CHANNEL_BYTES);
    if (!shared) return 2;
    wchar_t path[MAX_PATH];
    if (!MultiByteToWideChar(CP_UTF8, 0, shared->library, -1, path, MAX_PATH))
        return refuse(shared, "the path", "too long");
    HMODULE library = LoadLibraryExW(path, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
    if (!library) return refuse(shared, "LoadLibrary", "the library does not load");
    Serve *serve = (Serve *)(void *)GetProcAddress(library, SERVE_SYMBOL);
    if (!serve) return refuse(shared, "the library has no " SERVE_SYMBOL, NULL);
    int status = serve(shared, &handles);
    fflush(NULL);
    ExitProcess((UINT)status);
}
#else
/* Descriptors the host left open without close-on-exec are not the worker's to keep: a socket
   or a pipe of the host would otherwise stay open as long as the worker lives. */
static void closeInherited(void) {
    DIR *folder = opendir("/proc/self/fd");
    if (!folder) return;
    int own = dirfd(folder);
    struct dirent *entry;
    while ((entry = readdir(folder))) {
        int fd = atoi(entry->d_name);
        if (fd > 4 && fd != own) close(fd);
    }
    closedir(folder);
}

int main(void) {
    Shared *shared = (Shared *)mmap(NULL, CHANNEL_BYTES, PROT_READ | PROT_WRITE, MAP_SHARED, 3, 0);
    if (shared == MAP_FAILED) return 2;
    close(3);
    closeInherited();
    void *library = dlopen(shared->library, RTLD_NOW | RTLD_LOCAL);
    if (!library) return refuse(shared, "dlopen", dlerror());
    Serve *serve = (Serve *)dlsym(library, SERVE_SYMBOL);
    if (!serve) return refuse(shared, "the library has no " SERVE_SYMBOL, NULL);
    Handles handles = {4, 0, 0};
    int status = serve(shared, &handles);
    fflush(NULL);
    _exit(status); /* no exit handlers: the instance is freed, and what pythonfmu leaves at exit is not ours */
}
#endif
