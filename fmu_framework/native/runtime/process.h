/*
 * What every copy of this project's native layer in one process shares (process.c): the lock
 * under which a Python is found, started or joined and pythonfmu's library is loaded, and the
 * copies of that library already loaded.
 */
#ifndef PROCESS_H
#define PROCESS_H

#ifndef _WIN32
#pragma GCC visibility push(hidden)
#endif

/* The process-wide lock: every FMU of this project (any build, FMI 2.0 or 3.0, plain or
   self-contained) in this process takes the same one. Not recursive. */
void processLock(void);
void processUnlock(void);

/* The copy of pythonfmu's (pythonfmu3's) library with this identity (a hash of its bytes) that an
   FMU of this process loaded, NULL if none; and the record of a newly loaded one (ignored when the
   table is full: that copy is then simply not shared). The caller holds the lock. */
void *processLibrary(unsigned long long identity);
void processAddLibrary(unsigned long long identity, void *library);

/* Why a Python failed to start in this process (it is half-started then, and no other may be
   started), NULL if none did; and the record of such a failure. The caller holds the lock. */
const char *processFailure(void);
void processFail(const char *reason);

#ifndef _WIN32
#pragma GCC visibility pop
#endif

#endif
