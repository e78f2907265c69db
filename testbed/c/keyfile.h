/*
 * The pre-shared key file (docs/testbed-protocol.md, "Keys"): 64 hexadecimal digits that only its
 * owner may read, refused with the same rules and messages as testbed/keys.py.
 */
#ifndef TESTBED_KEYFILE_H
#define TESTBED_KEYFILE_H

#include <stddef.h>
#include <stdint.h>

#include "protocol.h"

/* The key in the file at path: 0, or -1 with the reason and what to do into error. */
int keyfile_load(const char *path, uint8_t key[PROTOCOL_KEY_SIZE], char *error, size_t error_size);

#endif
