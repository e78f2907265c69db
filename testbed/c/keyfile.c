#include "keyfile.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

enum { TEXT_SIZE = 4 * PROTOCOL_KEY_SIZE }; /* keys.py reads this much of the file, no more */

/* the whitespace of Python's str.strip() among ASCII characters */
static int strip_space(unsigned char c) { return c == ' ' || (c >= '\t' && c <= '\r') || (c >= 0x1c && c <= 0x1f); }

/* the whitespace bytes.fromhex() skips between pairs of digits */
static int hex_space(unsigned char c) { return c == ' ' || (c >= '\t' && c <= '\r'); }

static int hex_digit(unsigned char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* the key of text[0 .. size) as keys.py reads it, bytes.fromhex(text.strip()): 0, or -1 */
static int parse(const unsigned char *text, size_t size, uint8_t key[PROTOCOL_KEY_SIZE]) {
    size_t start = 0, end = size, count = 0;
    while (start < end && strip_space(text[start])) start++;
    while (end > start && strip_space(text[end - 1])) end--;
    for (size_t i = start; i < end;) {
        int high, low;
        if (hex_space(text[i])) {
            i++;
            continue;
        }
        if (i + 1 >= end || (high = hex_digit(text[i])) < 0 || (low = hex_digit(text[i + 1])) < 0 ||
            count == PROTOCOL_KEY_SIZE)
            return -1;
        key[count++] = (uint8_t)(high << 4 | low);
        i += 2;
    }
    return count == PROTOCOL_KEY_SIZE ? 0 : -1;
}

int keyfile_load(const char *path, uint8_t key[PROTOCOL_KEY_SIZE], char *error, size_t error_size) {
    unsigned char text[TEXT_SIZE];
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
    if (parse(text, size, key) != 0) {
        snprintf(error, error_size, "key file %s does not hold %d hexadecimal digits; make one with `crane-testbed "
                 "keygen FILE`", path, 2 * PROTOCOL_KEY_SIZE);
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
