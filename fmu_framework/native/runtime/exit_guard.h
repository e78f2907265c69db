/*
 * The exit guard (exit_guard.c): pythonfmu's export library, whose PyState is released twice at
 * the exit of a Linux process, releases it once, before its own handlers run.
 */
#ifndef EXIT_GUARD_H
#define EXIT_GUARD_H

#ifndef _WIN32
#pragma GCC visibility push(hidden)

/* Registers the inner ``library`` (loaded from ``path``, never to be unloaded)'s own
   finalizePythonInterpreter, found where the build's ``record`` (resources/python-runtime.txt)
   says, as an exit handler that runs before the library's static destructors. Call it once per
   loaded copy of the library, right after it is loaded. Returns NULL, or why the guard could not
   be installed (static text). */
const char *installExitGuard(void *library, const char *path, const char *record);

#pragma GCC visibility pop
#endif

#endif
