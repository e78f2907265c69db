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
 * only the FMI functions), so its address is read from the library's symbol table (.symtab) and
 * checked against an exported FMI function found both ways. The handler registered is the
 * library's own function, for no DSO: the library is never unloaded (RTLD_NODELETE), while this
 * layer may be unloaded long before exit. Where the symbol is missing (a stripped library, or a
 * later pythonfmu that changed it), nothing is registered and the reason is returned.
 *
 * Windows: DllMain's DLL_PROCESS_DETACH calls finalizePythonInterpreter before the C runtime runs
 * the DLL's static destructors, so the order is right there and nothing is done.
 */
#ifndef _WIN32
#define _GNU_SOURCE /* dlinfo, RTLD_DI_LINKMAP */
#endif
#include "exit_guard.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef _WIN32
#include <dlfcn.h>
#include <elf.h>
#include <link.h>

#define MAX_LIBRARY_BYTES (256 << 20)

/* glibc's registration of an exit handler; a NULL dso_handle ties it to no library. */
extern int __cxa_atexit(void (*function)(void *), void *argument, void *dsoHandle);

static char status[512];

/* The st_value of the defined function ``name`` in the symbol table [symbols, symbols + count)
   with its names in [names, names + namesSize); 0 if there is none. */
static Elf64_Addr functionValue(const Elf64_Sym *symbols, size_t count, const char *names, size_t namesSize,
                                const char *name) {
    for (size_t i = 0; i < count; i++) {
        if (symbols[i].st_name >= namesSize || symbols[i].st_shndx == SHN_UNDEF) continue;
        if (ELF64_ST_TYPE(symbols[i].st_info) != STT_FUNC) continue;
        const char *candidate = names + symbols[i].st_name;
        if (strnlen(candidate, namesSize - symbols[i].st_name) < namesSize - symbols[i].st_name &&
            strcmp(candidate, name) == 0)
            return symbols[i].st_value;
    }
    return 0;
}

/* The file's bytes (malloc'd) and their count, NULL if it cannot be read. */
static unsigned char *readFile(const char *path, size_t *size) {
    FILE *file = fopen(path, "rb");
    if (!file) return NULL;
    unsigned char *bytes = NULL;
    long length = fseek(file, 0, SEEK_END) == 0 ? ftell(file) : -1;
    if (length > 0 && length <= MAX_LIBRARY_BYTES && fseek(file, 0, SEEK_SET) == 0) {
        bytes = (unsigned char *)malloc((size_t)length);
        if (bytes && fread(bytes, 1, (size_t)length, file) != (size_t)length) {
            free(bytes);
            bytes = NULL;
        }
    }
    fclose(file);
    *size = bytes ? (size_t)length : 0;
    return bytes;
}

/* The address of finalizePythonInterpreter in the loaded ``library`` read from ``path``, or NULL
   and the reason in ``status``. */
static void *findFinalizer(void *library, const char *path) {
    static const char *const exported[] = {"fmi2Instantiate", "fmi3InstantiateCoSimulation"};
    struct link_map *map = NULL;
    if (dlinfo(library, RTLD_DI_LINKMAP, &map) != 0 || !map) {
        snprintf(status, sizeof(status), "the load address of %s is unknown", path);
        return NULL;
    }
    size_t size;
    unsigned char *bytes = readFile(path, &size);
    if (!bytes) {
        snprintf(status, sizeof(status), "%s cannot be read", path);
        return NULL;
    }
    void *found = NULL;
    const Elf64_Ehdr *header = (const Elf64_Ehdr *)bytes;
    if (size < sizeof(*header) || memcmp(header->e_ident, ELFMAG, SELFMAG) != 0 ||
        header->e_ident[EI_CLASS] != ELFCLASS64 || header->e_shentsize != sizeof(Elf64_Shdr) ||
        header->e_shoff > size || (size - header->e_shoff) / sizeof(Elf64_Shdr) < header->e_shnum) {
        snprintf(status, sizeof(status), "%s is not a 64-bit ELF library", path);
        free(bytes);
        return NULL;
    }
    const Elf64_Shdr *sections = (const Elf64_Shdr *)(bytes + header->e_shoff);
    for (unsigned i = 0; i < header->e_shnum && !found; i++) {
        const Elf64_Shdr *table = &sections[i];
        if (table->sh_type != SHT_SYMTAB || table->sh_link >= header->e_shnum) continue;
        const Elf64_Shdr *strings = &sections[table->sh_link];
        if (table->sh_offset > size || table->sh_size > size - table->sh_offset || strings->sh_offset > size ||
            strings->sh_size > size - strings->sh_offset)
            continue;
        const Elf64_Sym *symbols = (const Elf64_Sym *)(bytes + table->sh_offset);
        size_t count = table->sh_size / sizeof(Elf64_Sym);
        const char *names = (const char *)(bytes + strings->sh_offset);
        Elf64_Addr finalizer = functionValue(symbols, count, names, strings->sh_size, "finalizePythonInterpreter");
        if (!finalizer) continue;
        for (size_t k = 0; k < sizeof(exported) / sizeof(exported[0]) && !found; k++) {
            void *address = dlsym(library, exported[k]);
            Elf64_Addr value = functionValue(symbols, count, names, strings->sh_size, exported[k]);
            if (address && value && (void *)(map->l_addr + value) == address)
                found = (void *)(map->l_addr + finalizer);
        }
    }
    free(bytes);
    if (!found)
        snprintf(status, sizeof(status), "%s has no finalizePythonInterpreter in a symbol table that "
                 "matches its loaded FMI functions", path);
    return found;
}

const char *installExitGuard(void *library, const char *path) {
    void *finalizer = findFinalizer(library, path);
    if (!finalizer) return status;
    /* the function takes no argument; the one passed by the exit handler's call is ignored */
    void (*handler)(void *) = (void (*)(void *))finalizer;
    if (__cxa_atexit(handler, NULL, NULL) != 0) {
        snprintf(status, sizeof(status), "no exit handler could be registered");
        return status;
    }
    return NULL;
}
#endif
