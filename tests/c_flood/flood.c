/*
 * A flood for the testbed's tests: COUNT valid HELLOs of protocol version 3 under the all-zero key
 * (a link without a key, on loopback), each with a new nonce, sent to HOST:PORT as fast as one core
 * can, in batches of sendmmsg. Each makes the testbed derive a session key and answer a WELCOME,
 * which costs it several times what a HELLO costs the sender: its socket never runs empty.
 * Prints how many it sent.
 *
 *     flood HOST PORT COUNT
 */
#define _GNU_SOURCE
#include <arpa/inet.h>
#include <netinet/in.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include <openssl/evp.h>
#include <openssl/hmac.h>

enum { BATCH = 64, SIZE = 60 }; /* a HELLO: 20 bytes of header, a 16-byte nonce, the patience, a 16-byte MAC */

int main(int argc, char **argv) {
    struct sockaddr_in to;
    struct mmsghdr messages[BATCH];
    struct iovec parts[BATCH];
    /* magic "CRRY", version 3, type 3 (HELLO), session 0, sequence 0, the nonce, a patience of 0.2 s, the MAC */
    static unsigned char datagrams[BATCH][SIZE];
    static const unsigned char key[32]; /* all zero: no key */
    long count, sent = 0;
    int s;
    if (argc != 4 || (count = atol(argv[3])) <= 0) {
        fprintf(stderr, "usage: flood HOST PORT COUNT\n");
        return 2;
    }
    memset(&to, 0, sizeof to);
    to.sin_family = AF_INET;
    to.sin_port = htons((unsigned short)atoi(argv[2]));
    if (inet_pton(AF_INET, argv[1], &to.sin_addr) != 1 || (s = socket(AF_INET, SOCK_DGRAM, 0)) < 0) {
        perror("flood");
        return 1;
    }
    memset(messages, 0, sizeof messages);
    for (int i = 0; i < BATCH; i++) {
        parts[i].iov_base = datagrams[i];
        parts[i].iov_len = SIZE;
        messages[i].msg_hdr.msg_name = &to;
        messages[i].msg_hdr.msg_namelen = sizeof to;
        messages[i].msg_hdr.msg_iov = &parts[i];
        messages[i].msg_hdr.msg_iovlen = 1;
    }
    while (sent < count) {
        const unsigned batch = (unsigned)(count - sent < BATCH ? count - sent : BATCH);
        for (unsigned i = 0; i < batch; i++) {
            unsigned char mac[EVP_MAX_MD_SIZE], *d = datagrams[i];
            unsigned int size = 0;
            const unsigned long long nonce = (unsigned long long)(sent + i) + 1;
            memcpy(d, "CRRY\x03\x00\x03\x00", 8);
            memset(d + 8, 0, 12);
            memset(d + 20, 0, 16);
            memcpy(d + 20, &nonce, sizeof nonce);
            memcpy(d + 36, "\x9a\x99\x99\x99\x99\x99\xc9\x3f", 8); /* 0.2, little-endian */
            HMAC(EVP_sha256(), key, sizeof key, d, 44, mac, &size);
            memcpy(d + 44, mac, 16);
        }
        const int n = sendmmsg(s, messages, batch, 0);
        if (n < 0) continue; /* a full socket buffer: try again */
        sent += n;
    }
    printf("sent %ld\n", sent);
    close(s);
    return 0;
}
