/*
 * The exit guard: pythonfmu's (and pythonfmu3's) export library releases its Python state twice
 * when a Linux process exits; this file makes the second release find nothing.
 *
 * The mechanism (seen under valgrind at every exit of a Python host, and the cause of the rare
 * "corrupted double-linked list" abort): the library keeps its PyState in a namespace-scope
 * std::shared_ptr. The shared_ptr's C++ destructor is registered with __cxa_atexit when the
 * library is loaded, and the library's ELF destructor (onLibraryUnload, in .fini_array) calls
 * finalizePythonInterpreter(), which assigns nullptr to that same shared_ptr. At exit glibc runs
 * the __cxa_atexit handlers first, newest first, and the libraries' .fini_array last (_dl_fini,
 * registered before main). So the shared_ptr is destroyed, which deletes the PyState and its
 * control block (allocated by make_shared in pythonfmu::createInstance), and is then assigned:
 * the assignment releases the freed control block once more. That reads freed memory at every
 * exit, and when the freed block's use count happens to read 1 it deletes it a second time.
 *
 * The guard calls finalizePythonInterpreter() before that destructor runs: it is registered as an
 * exit handler right after the library is loaded, so it runs before the library's own handler.
 * The shared_ptr is then empty when its destructor runs and when onLibraryUnload assigns it
 * again, and both do nothing. It releases nothing else: the PyState never owns the interpreter
 * here (python_runtime.c brings the Python up before the library is loaded, so the PyState's
 * thread finds it initialized and ends at once), and the instances do not hold it.
 *
 * finalizePythonInterpreter is extern "C" but not exported (the library's version script exports
 * only the FMI functions), and a stripped library has no symbol table to find it in. So the build
 * reads its address from the library's symbol table (fmu_framework/build.py, with pyelftools) and
 * records it in resources/python-runtime.txt with an exported FMI function's address and a hash
 * of the library's executable segment:
 *     exit-guard <FNV-1a 64 of the segment, hex> <finalizer address, hex> <function> <its address, hex>
 * At run time the guard is armed only if the segment loaded in memory has that hash (stripping
 * keeps the code as it is; another build of the library does not) and the function is where the
 * record says. The handler registered is the library's own function, for no DSO: the library is
 * never unloaded (RTLD_NODELETE), while this layer may be unloaded long before exit. Where the
 * record is missing or does not match, nothing is registered and the reason is returned.
 *
 * Windows: DllMain's DLL_PROCESS_DETACH calls finalizePythonInterpreter before the C runtime runs
 * the DLL's static destructors, so the order is right there and nothing is done.
 */
#ifndef _WIN32
#define _GNU_SOURCE /* dlinfo, RTLD_DI_LINKMAP, dl_iterate_phdr */
#endif
#include "exit_guard.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef _WIN32
#include <dlfcn.h>
#include <elf.h>
#include <link.h>

/* glibc's registration of an exit handler; a NULL dso_handle ties it to no library. */
extern int __cxa_atexit(void (*function)(void *), void *argument, void *dsoHandle);

static char status[1024];

/* The recorded line's fields; 0 if the record has none. */
typedef struct {
    unsigned long long hash, finalizer, anchor;
    char function[64];
} Guard;

static int readGuard(const char *record, Guard *guard) {
    FILE *file = fopen(record, "r");
    if (!file) return 0;
    char line[512];
    int found = 0;
    while (!found && fgets(line, sizeof(line), file))
        found = sscanf(line, "exit-guard %llx %llx %63s %llx", &guard->hash, &guard->finalizer, guard->function,
                       &guard->anchor) == 4;
    fclose(file);
    return found;
}

/* The FNV-1a 64 hash of the executable segment of the loaded object ``map``; 0 if it has none. */
typedef struct {
    ElfW(Addr) base;
    unsigned long long hash;
} Segment;

static int hashSegment(struct dl_phdr_info *info, size_t size, void *data) {
    (void)size;
    Segment *segment = (Segment *)data;
    if (info->dlpi_addr != segment->base) return 0;
    for (int i = 0; i < info->dlpi_phnum; i++) {
        const ElfW(Phdr) *header = &info->dlpi_phdr[i];
        if (header->p_type != PT_LOAD || !(header->p_flags & PF_X)) continue;
        const unsigned char *bytes = (const unsigned char *)(info->dlpi_addr + header->p_vaddr);
        unsigned long long hash = 14695981039346656037ULL;
        for (ElfW(Xword) k = 0; k < header->p_filesz; k++) hash = (hash ^ bytes[k]) * 1099511628211ULL;
        segment->hash = hash;
        return 1;
    }
    return 1;
}

const char *installExitGuard(void *library, const char *path, const char *record) {
    Guard guard;
    struct link_map *map = NULL;
    if (!readGuard(record, &guard)) {
        snprintf(status, sizeof(status), "the build's record %s has no exit-guard line for %s", record, path);
        return status;
    }
    if (dlinfo(library, RTLD_DI_LINKMAP, &map) != 0 || !map) {
        snprintf(status, sizeof(status), "the load address of %s is unknown", path);
        return status;
    }
    Segment segment = {map->l_addr, 0};
    dl_iterate_phdr(hashSegment, &segment);
    void *anchor = dlsym(library, guard.function);
    if (segment.hash != guard.hash || !anchor || (ElfW(Addr))anchor != map->l_addr + guard.anchor) {
        snprintf(status, sizeof(status), "%s is not the library the build recorded (its code's hash is %016llx, the "
                 "record's %016llx)", path, segment.hash, guard.hash);
        return status;
    }
    /* the function takes no argument; the one passed by the exit handler's call is ignored */
    void (*handler)(void *) = (void (*)(void *))(map->l_addr + guard.finalizer);
    if (__cxa_atexit(handler, NULL, NULL) != 0) {
        snprintf(status, sizeof(status), "no exit handler could be registered");
        return status;
    }
    return NULL;
}
#endif
