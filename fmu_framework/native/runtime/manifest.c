/*
 * manifestCheck (manifest.h): each file a self-contained FMU's manifest lists is read whole and
 * its SHA-256 (sha256.c) compared with the one the build recorded. A manifest names files inside
 * the FMU only: a path that is absolute, has a drive or a backslash, or has a '..' component is
 * refused before any file is opened.
 */
#include "manifest.h"

#include "sha256.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#endif

/* Longest path of a listed file or of the FMU's root, in bytes. */
#define PATH_BYTES 4096

/* Opens ``path`` (UTF-8) for reading bytes: Windows' fopen would read it in the ANSI code page. */
static FILE *openBytes(const char *path) {
#ifdef _WIN32
    wchar_t wide[PATH_BYTES];
    if (!MultiByteToWideChar(CP_UTF8, 0, path, -1, wide, PATH_BYTES)) {
        errno = ENAMETOOLONG;
        return NULL;
    }
    return _wfopen(wide, L"rb");
#else
    return fopen(path, "rb");
#endif
}

/* Why ``path`` (a manifest's entry) is refused, or NULL. */
static const char *refused(const char *path) {
    if (!*path) return "it is empty";
    if (path[0] == '/') return "it is absolute";
    if (strchr(path, '\\')) return "it has a backslash (the manifest separates folders with '/')";
    if (strchr(path, ':')) return "it has a ':' (a Windows drive or stream)";
    for (const char *part = path; part;) {
        if (part[0] == '.' && part[1] == '.' && (part[2] == '/' || part[2] == '\0'))
            return "it has a '..' component, which could leave the FMU";
        part = strchr(part, '/');
        if (part) part++;
    }
    return NULL;
}

/* The SHA-256 of the file ``path`` into ``digest``; 0, or the errno of the failed open or read. */
static int digestOf(const char *path, unsigned char digest[SHA256_BYTES]) {
    FILE *file = openBytes(path);
    if (!file) return errno ? errno : ENOENT;
    Sha256 context;
    sha256Start(&context);
    unsigned char buffer[65536];
    size_t read;
    while ((read = fread(buffer, 1, sizeof(buffer), file)) > 0) sha256Add(&context, buffer, read);
    int failed = ferror(file) ? (errno ? errno : EIO) : 0;
    fclose(file);
    sha256Finish(&context, digest);
    return failed;
}

static int isHex(char c) {
    return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f') || (c >= 'A' && c <= 'F');
}

/* ``root`` and ``relative`` joined with one '/' into ``out``; 0 when it does not fit. */
static int join(const char *root, const char *relative, char *out, size_t size) {
    size_t length = strlen(root);
    const char *separator = length && (root[length - 1] == '/' || root[length - 1] == '\\') ? "" : "/";
    int written = snprintf(out, size, "%s%s%s", root, separator, relative);
    return written >= 0 && (size_t)written < size;
}

const char *manifestCheck(const char *fmuRoot, char *problem, size_t size) {
    char path[PATH_BYTES];
    if (!join(fmuRoot, MANIFEST_PATH, path, sizeof(path))) {
        snprintf(problem, size, "the FMU's folder %s is too long a path (%d bytes at most)", fmuRoot, PATH_BYTES);
        return problem;
    }
    FILE *manifest = openBytes(path);
    if (!manifest) {
        snprintf(problem, size, "%s cannot be read: %s", MANIFEST_PATH, strerror(errno));
        return problem;
    }
    const char *result = NULL;
    char line[PATH_BYTES + 2 * SHA256_BYTES + 8];
    int number = 0, files = 0;
    while (!result && fgets(line, sizeof(line), manifest)) {
        number++;
        size_t length = strlen(line);
        if (length && line[length - 1] != '\n' && !feof(manifest)) {
            snprintf(problem, size, "line %d of %s is longer than %d bytes", number, MANIFEST_PATH, (int)sizeof(line));
            result = problem;
            break;
        }
        while (length && (line[length - 1] == '\n' || line[length - 1] == '\r')) line[--length] = '\0';
        if (!length) continue;
        int hex = 0;
        while (hex < 2 * SHA256_BYTES && isHex(line[hex])) hex++;
        if (hex != 2 * SHA256_BYTES || line[hex] != ' ' || (line[hex + 1] != ' ' && line[hex + 1] != '*')) {
            snprintf(problem, size, "line %d of %s is not \"<SHA-256 in 64 hexadecimal digits>  <path>\": %.80s",
                     number, MANIFEST_PATH, line);
            result = problem;
            break;
        }
        line[hex] = '\0';
        for (char *c = line; *c; c++) /* sha256sum writes lower case, and reads either */
            if (*c >= 'A' && *c <= 'F') *c = (char)(*c - 'A' + 'a');
        const char *recorded = line, *listed = line + hex + 2;
        const char *why = refused(listed);
        if (why) {
            snprintf(problem, size, "line %d of %s names %s, which is refused: %s", number, MANIFEST_PATH, listed, why);
            result = problem;
            break;
        }
        char file[PATH_BYTES];
        if (!join(fmuRoot, listed, file, sizeof(file))) {
            snprintf(problem, size, "%s: its path in the FMU is longer than %d bytes", listed, PATH_BYTES);
            result = problem;
            break;
        }
        unsigned char digest[SHA256_BYTES];
        char actual[2 * SHA256_BYTES + 1];
        int error = digestOf(file, digest);
        sha256Hex(digest, actual);
        if (error) {
            snprintf(problem, size, "%s is missing or unreadable (%s): the build recorded it with SHA-256 %s", listed,
                     strerror(error), recorded);
            result = problem;
        } else if (strcmp(actual, recorded) != 0) {
            snprintf(problem, size, "%s was modified after the build: its SHA-256 is %s, the build recorded %s", listed,
                     actual, recorded);
            result = problem;
        }
        files++;
    }
    if (!result && ferror(manifest)) {
        snprintf(problem, size, "%s cannot be read: %s", MANIFEST_PATH, strerror(errno));
        result = problem;
    }
    fclose(manifest);
    if (!result && files == 0) {
        snprintf(problem, size, "%s lists no file", MANIFEST_PATH);
        result = problem;
    }
    return result;
}
