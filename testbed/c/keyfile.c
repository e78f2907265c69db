#include "keyfile.h"

#include <errno.h>
#include <fcntl.h>
#include <pwd.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <openssl/crypto.h>

enum { MAX_SIZE = 65536 }; /* [bytes] read of a key file at most, as keys.py's MAX_KEY_FILE */

static int hex_digit(unsigned char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* the key of text[0 .. size) as keys.py's parse reads it: exactly 64 hexadecimal digits, and a
 * newline or nothing after them; 0, or -1 */
static int parse(const unsigned char *text, size_t size, uint8_t key[PROTOCOL_KEY_SIZE]) {
    if (size == 2 * PROTOCOL_KEY_SIZE + 1 && text[size - 1] == '\n') size--;
    if (size != 2 * PROTOCOL_KEY_SIZE) return -1;
    for (size_t i = 0; i < PROTOCOL_KEY_SIZE; i++) {
        const int high = hex_digit(text[2 * i]), low = hex_digit(text[2 * i + 1]);
        if (high < 0 || low < 0) return -1;
        key[i] = (uint8_t)(high << 4 | low);
    }
    return 0;
}

/* "UID (NAME)", or "UID" without a name, as keys.py's _user */
static void user_text(uid_t uid, char *text, size_t size) {
    const struct passwd *entry = getpwuid(uid);
    if (entry && entry->pw_name)
        snprintf(text, size, "%lu (%s)", (unsigned long)uid, entry->pw_name);
    else
        snprintf(text, size, "%lu", (unsigned long)uid);
}

int keyfile_load(const char *path, uint8_t key[PROTOCOL_KEY_SIZE], char *error, size_t error_size) {
    static unsigned char text[MAX_SIZE + 1]; /* main's alone, before any thread; cleansed after use */
    size_t size = 0;
    struct stat status;
    int all_zero = 1;
    /* no symbolic link followed, and checked by the descriptor read, so that the file cannot be
     * swapped between the check and the read; O_NONBLOCK so that a FIFO is refused, not waited on */
    const int descriptor = open(path, O_RDONLY | O_NOFOLLOW | O_NONBLOCK);
    if (descriptor < 0) {
        if (errno == ENOENT)
            snprintf(error, error_size, "key file %s does not exist; make one with `crane-testbed keygen %s` and copy "
                     "it to both ends", path, path);
        else
            snprintf(error, error_size, "cannot read key file %s: %s", path, strerror(errno));
        return -1;
    }
    if (fstat(descriptor, &status) != 0) {
        snprintf(error, error_size, "cannot read key file %s: %s", path, strerror(errno));
        close(descriptor);
        return -1;
    }
    if (!S_ISREG(status.st_mode)) {
        snprintf(error, error_size, "key file %s is not a regular file", path);
        close(descriptor);
        return -1;
    }
    if (status.st_mode & 077) {
        snprintf(error, error_size, "key file %s can be read or written by others than its owner (mode %04o): a key "
                 "others can read authenticates nothing; `chmod 600 %s`", path, (unsigned)(status.st_mode & 07777),
                 path);
        close(descriptor);
        return -1;
    }
    if (status.st_uid != geteuid() && status.st_uid != 0) {
        char owner[128], own[128];
        user_text(status.st_uid, owner, sizeof owner);
        user_text(geteuid(), own, sizeof own);
        snprintf(error, error_size, "key file %s belongs to user %s, not to this process's user %s%s: each end must "
                 "own its copy of the key; `chown %lu %s`", path, owner, own, geteuid() == 0 ? "" : " or root",
                 (unsigned long)geteuid(), path);
        close(descriptor);
        return -1;
    }
    while (size < sizeof text) {
        const ssize_t got = read(descriptor, text + size, sizeof text - size);
        if (got < 0 && errno == EINTR) continue;
        if (got < 0) {
            snprintf(error, error_size, "cannot read key file %s: %s", path, strerror(errno));
            close(descriptor);
            return -1;
        }
        if (got == 0) break;
        size += (size_t)got;
    }
    close(descriptor);
    const int parsed = parse(text, size, key);
    OPENSSL_cleanse(text, size); /* the key's text: no copy of it left in memory */
    if (parsed != 0) {
        char held[64];
        if (size > MAX_SIZE)
            snprintf(held, sizeof held, "more than %d bytes", MAX_SIZE);
        else
            snprintf(held, sizeof held, "%zu bytes", size);
        OPENSSL_cleanse(key, PROTOCOL_KEY_SIZE);
        snprintf(error, error_size, "key file %s does not hold %d hexadecimal digits and a newline, nothing else (it "
                 "holds %s); make one with `crane-testbed keygen FILE`", path, 2 * PROTOCOL_KEY_SIZE, held);
        return -1;
    }
    for (int i = 0; i < PROTOCOL_KEY_SIZE; i++) all_zero &= key[i] == 0;
    if (all_zero) {
        snprintf(error, error_size, "key file %s holds the all-zero key, which is the public key of a link without "
                 "one", path);
        return -1;
    }
    return 0;
}
