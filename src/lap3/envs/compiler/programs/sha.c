/*
 * sha.c - SHA-1 and SHA-256 message digests.
 *
 * What it computes:
 *   Streaming implementations (init / update / final) of the SHA-1 and
 *   SHA-256 hash functions: message padding with the 64-bit bit length,
 *   big-endian word loading, the message schedule and the compression
 *   function of each algorithm.  After the published test vectors have
 *   been checked, a buffer of a few KB of pseudo-random bytes (from a
 *   fixed 32-bit LCG) is hashed repeatedly: every round hashes the whole
 *   buffer with both algorithms, then folds the digests back into the
 *   buffer, so each round depends on the previous one (iterated hashing).
 *   The same buffer is also hashed in irregular chunk sizes to check that
 *   the streaming code gives the same digest as a one-shot call.  A 32-bit
 *   checksum is taken over all digests.
 *
 * Reference: NIST FIPS PUB 180-4, "Secure Hash Standard (SHS)", 2015
 *   (section 5 padding, section 6.1 SHA-1, section 6.2 SHA-256).
 *
 * Published test vectors checked:
 *   - "abc":
 *       SHA-1   a9993e36 4706816a ba3e2571 7850c26c 9cd0d89d
 *       SHA-256 ba7816bf 8f01cfea 414140de 5dae2223
 *               b00361a3 96177a9c b410ff61 f20015ad
 *   - "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"
 *     (448 bits, two-block padding):
 *       SHA-1   84983e44 1c3bd26e baae4aa1 f95129e5 e54670f1
 *       SHA-256 248d6a61 d20638b8 e5c02693 0c3e6039
 *               a33ce459 64ff2167 f6ecedd4 19db06c1
 *   - "" (empty message):
 *       SHA-1   da39a3ee 5e6b4b0d 3255bfef 95601890 afd80709
 *       SHA-256 e3b0c442 98fc1c14 9afbf4c8 996fb924
 *               27ae41e4 649b934c a495991b 7852b855
 *
 * Output: one line "checksum xxxxxxxx"; exit status 0 only if every test
 * vector matches, the streaming and one-shot digests agree, and the
 * checksum equals the expected constant below.
 *
 * Written for lap3; named after the CHStone program of the same name.
 */
#include <stdio.h>
#include <stdint.h>
#include <string.h>
#include <stdlib.h>

#define EXPECTED_CHECKSUM 0xdbdbe056u

#define DATA_LEN 2048u
#define ROUNDS 3

/* ------------------------------------------------------------------ */
/* Common helpers                                                      */
/* ------------------------------------------------------------------ */

static uint32_t rotl32(uint32_t x, unsigned n)
{
    return (x << n) | (x >> (32u - n));
}

static uint32_t rotr32(uint32_t x, unsigned n)
{
    return (x >> n) | (x << (32u - n));
}

static uint32_t load_be32(const uint8_t *p)
{
    return ((uint32_t)p[0] << 24) | ((uint32_t)p[1] << 16) |
           ((uint32_t)p[2] << 8) | (uint32_t)p[3];
}

static void store_be32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v >> 24);
    p[1] = (uint8_t)(v >> 16);
    p[2] = (uint8_t)(v >> 8);
    p[3] = (uint8_t)v;
}

/* ------------------------------------------------------------------ */
/* SHA-1 (FIPS 180-4, 6.1)                                             */
/* ------------------------------------------------------------------ */

typedef struct {
    uint32_t h[5];
    uint64_t length;      /* message length in bytes */
    uint8_t block[64];
    unsigned used;        /* bytes in block[] */
} sha1_ctx;

static void sha1_init(sha1_ctx *c)
{
    c->h[0] = 0x67452301u;
    c->h[1] = 0xefcdab89u;
    c->h[2] = 0x98badcfeu;
    c->h[3] = 0x10325476u;
    c->h[4] = 0xc3d2e1f0u;
    c->length = 0;
    c->used = 0;
    memset(c->block, 0, sizeof c->block);
}

static uint32_t sha1_f(unsigned t, uint32_t b, uint32_t c, uint32_t d)
{
    if (t < 20)
        return (b & c) | (~b & d);          /* Ch */
    if (t < 40)
        return b ^ c ^ d;                   /* Parity */
    if (t < 60)
        return (b & c) | (b & d) | (c & d); /* Maj */
    return b ^ c ^ d;                       /* Parity */
}

static uint32_t sha1_k(unsigned t)
{
    if (t < 20)
        return 0x5a827999u;
    if (t < 40)
        return 0x6ed9eba1u;
    if (t < 60)
        return 0x8f1bbcdcu;
    return 0xca62c1d6u;
}

static void sha1_compress(uint32_t h[5], const uint8_t *blk)
{
    uint32_t w[80];
    uint32_t a, b, c, d, e, tmp;
    unsigned t;

    for (t = 0; t < 16; t++)
        w[t] = load_be32(blk + 4 * t);
    for (t = 16; t < 80; t++)
        w[t] = rotl32(w[t - 3] ^ w[t - 8] ^ w[t - 14] ^ w[t - 16], 1);

    a = h[0];
    b = h[1];
    c = h[2];
    d = h[3];
    e = h[4];
    for (t = 0; t < 80; t++) {
        tmp = rotl32(a, 5) + sha1_f(t, b, c, d) + e + sha1_k(t) + w[t];
        e = d;
        d = c;
        c = rotl32(b, 30);
        b = a;
        a = tmp;
    }
    h[0] += a;
    h[1] += b;
    h[2] += c;
    h[3] += d;
    h[4] += e;
}

static void sha1_update(sha1_ctx *c, const uint8_t *data, size_t len)
{
    c->length += len;
    while (len > 0) {
        if (c->used == 0 && len >= 64) {
            sha1_compress(c->h, data);
            data += 64;
            len -= 64;
        } else {
            size_t take = 64u - c->used;
            if (take > len)
                take = len;
            memcpy(c->block + c->used, data, take);
            c->used += (unsigned)take;
            data += take;
            len -= take;
            if (c->used == 64) {
                sha1_compress(c->h, c->block);
                c->used = 0;
            }
        }
    }
}

/* Padding (FIPS 180-4, 5.1.1): 0x80, zeros, 64-bit big-endian bit count. */
static void pad_block(uint8_t block[64], unsigned *used, uint64_t length,
                      void (*compress)(uint32_t *, const uint8_t *),
                      uint32_t *h)
{
    uint64_t bits = length * 8u;
    unsigned i;

    block[(*used)++] = 0x80;
    if (*used > 56) {
        while (*used < 64)
            block[(*used)++] = 0;
        compress(h, block);
        *used = 0;
    }
    while (*used < 56)
        block[(*used)++] = 0;
    for (i = 0; i < 8; i++)
        block[56 + i] = (uint8_t)(bits >> (56 - 8 * i));
    compress(h, block);
    *used = 0;
}

static void sha1_final(sha1_ctx *c, uint8_t out[20])
{
    unsigned i;
    pad_block(c->block, &c->used, c->length, sha1_compress, c->h);
    for (i = 0; i < 5; i++)
        store_be32(out + 4 * i, c->h[i]);
}

static void sha1(const uint8_t *data, size_t len, uint8_t out[20])
{
    sha1_ctx c;
    sha1_init(&c);
    sha1_update(&c, data, len);
    sha1_final(&c, out);
}

/* ------------------------------------------------------------------ */
/* SHA-256 (FIPS 180-4, 6.2)                                           */
/* ------------------------------------------------------------------ */

static const uint32_t K256[64] = {
    0x428a2f98u, 0x71374491u, 0xb5c0fbcfu, 0xe9b5dba5u,
    0x3956c25bu, 0x59f111f1u, 0x923f82a4u, 0xab1c5ed5u,
    0xd807aa98u, 0x12835b01u, 0x243185beu, 0x550c7dc3u,
    0x72be5d74u, 0x80deb1feu, 0x9bdc06a7u, 0xc19bf174u,
    0xe49b69c1u, 0xefbe4786u, 0x0fc19dc6u, 0x240ca1ccu,
    0x2de92c6fu, 0x4a7484aau, 0x5cb0a9dcu, 0x76f988dau,
    0x983e5152u, 0xa831c66du, 0xb00327c8u, 0xbf597fc7u,
    0xc6e00bf3u, 0xd5a79147u, 0x06ca6351u, 0x14292967u,
    0x27b70a85u, 0x2e1b2138u, 0x4d2c6dfcu, 0x53380d13u,
    0x650a7354u, 0x766a0abbu, 0x81c2c92eu, 0x92722c85u,
    0xa2bfe8a1u, 0xa81a664bu, 0xc24b8b70u, 0xc76c51a3u,
    0xd192e819u, 0xd6990624u, 0xf40e3585u, 0x106aa070u,
    0x19a4c116u, 0x1e376c08u, 0x2748774cu, 0x34b0bcb5u,
    0x391c0cb3u, 0x4ed8aa4au, 0x5b9cca4fu, 0x682e6ff3u,
    0x748f82eeu, 0x78a5636fu, 0x84c87814u, 0x8cc70208u,
    0x90befffau, 0xa4506cebu, 0xbef9a3f7u, 0xc67178f2u
};

typedef struct {
    uint32_t h[8];
    uint64_t length;
    uint8_t block[64];
    unsigned used;
} sha256_ctx;

static void sha256_init(sha256_ctx *c)
{
    static const uint32_t iv[8] = {
        0x6a09e667u, 0xbb67ae85u, 0x3c6ef372u, 0xa54ff53au,
        0x510e527fu, 0x9b05688cu, 0x1f83d9abu, 0x5be0cd19u
    };
    unsigned i;
    for (i = 0; i < 8; i++)
        c->h[i] = iv[i];
    c->length = 0;
    c->used = 0;
    memset(c->block, 0, sizeof c->block);
}

static uint32_t big_sigma0(uint32_t x) { return rotr32(x, 2) ^ rotr32(x, 13) ^ rotr32(x, 22); }
static uint32_t big_sigma1(uint32_t x) { return rotr32(x, 6) ^ rotr32(x, 11) ^ rotr32(x, 25); }
static uint32_t small_sigma0(uint32_t x) { return rotr32(x, 7) ^ rotr32(x, 18) ^ (x >> 3); }
static uint32_t small_sigma1(uint32_t x) { return rotr32(x, 17) ^ rotr32(x, 19) ^ (x >> 10); }
static uint32_t ch(uint32_t x, uint32_t y, uint32_t z) { return (x & y) ^ (~x & z); }
static uint32_t maj(uint32_t x, uint32_t y, uint32_t z) { return (x & y) ^ (x & z) ^ (y & z); }

static void sha256_compress(uint32_t h[8], const uint8_t *blk)
{
    uint32_t w[64];
    uint32_t s[8];
    uint32_t t1, t2;
    unsigned t, i;

    for (t = 0; t < 16; t++)
        w[t] = load_be32(blk + 4 * t);
    for (t = 16; t < 64; t++)
        w[t] = small_sigma1(w[t - 2]) + w[t - 7] + small_sigma0(w[t - 15]) + w[t - 16];

    for (i = 0; i < 8; i++)
        s[i] = h[i];
    for (t = 0; t < 64; t++) {
        t1 = s[7] + big_sigma1(s[4]) + ch(s[4], s[5], s[6]) + K256[t] + w[t];
        t2 = big_sigma0(s[0]) + maj(s[0], s[1], s[2]);
        s[7] = s[6];
        s[6] = s[5];
        s[5] = s[4];
        s[4] = s[3] + t1;
        s[3] = s[2];
        s[2] = s[1];
        s[1] = s[0];
        s[0] = t1 + t2;
    }
    for (i = 0; i < 8; i++)
        h[i] += s[i];
}

static void sha256_update(sha256_ctx *c, const uint8_t *data, size_t len)
{
    c->length += len;
    while (len > 0) {
        if (c->used == 0 && len >= 64) {
            sha256_compress(c->h, data);
            data += 64;
            len -= 64;
        } else {
            size_t take = 64u - c->used;
            if (take > len)
                take = len;
            memcpy(c->block + c->used, data, take);
            c->used += (unsigned)take;
            data += take;
            len -= take;
            if (c->used == 64) {
                sha256_compress(c->h, c->block);
                c->used = 0;
            }
        }
    }
}

static void sha256_final(sha256_ctx *c, uint8_t out[32])
{
    unsigned i;
    pad_block(c->block, &c->used, c->length, sha256_compress, c->h);
    for (i = 0; i < 8; i++)
        store_be32(out + 4 * i, c->h[i]);
}

static void sha256(const uint8_t *data, size_t len, uint8_t out[32])
{
    sha256_ctx c;
    sha256_init(&c);
    sha256_update(&c, data, len);
    sha256_final(&c, out);
}

/* ------------------------------------------------------------------ */
/* Test driver                                                         */
/* ------------------------------------------------------------------ */

struct vector {
    const char *msg;
    uint32_t sha1[5];
    uint32_t sha256[8];
};

static const struct vector vectors[3] = {
    { "abc",
      { 0xa9993e36u, 0x4706816au, 0xba3e2571u, 0x7850c26cu, 0x9cd0d89du },
      { 0xba7816bfu, 0x8f01cfeau, 0x414140deu, 0x5dae2223u,
        0xb00361a3u, 0x96177a9cu, 0xb410ff61u, 0xf20015adu } },
    { "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq",
      { 0x84983e44u, 0x1c3bd26eu, 0xbaae4aa1u, 0xf95129e5u, 0xe54670f1u },
      { 0x248d6a61u, 0xd20638b8u, 0xe5c02693u, 0x0c3e6039u,
        0xa33ce459u, 0x64ff2167u, 0xf6ecedd4u, 0x19db06c1u } },
    { "",
      { 0xda39a3eeu, 0x5e6b4b0du, 0x3255bfefu, 0x95601890u, 0xafd80709u },
      { 0xe3b0c442u, 0x98fc1c14u, 0x9afbf4c8u, 0x996fb924u,
        0x27ae41e4u, 0x649b934cu, 0xa495991bu, 0x7852b855u } }
};

static uint32_t checksum_digest(uint32_t sum, const uint8_t *d, unsigned n)
{
    unsigned i;
    for (i = 0; i < n; i += 4) {
        sum ^= load_be32(d + i);
        sum = rotl32(sum, 7) * 0x9e3779b1u + 0x7f4a7c15u;
    }
    return sum;
}

static int digest_matches(const uint8_t *d, const uint32_t *words, unsigned nwords)
{
    unsigned i;
    for (i = 0; i < nwords; i++)
        if (load_be32(d + 4 * i) != words[i])
            return 0;
    return 1;
}

static void print_digest(const char *what, const uint8_t *d, unsigned n)
{
    unsigned i;
    fprintf(stderr, "%s:", what);
    for (i = 0; i < n; i++)
        fprintf(stderr, "%02x", d[i]);
    fprintf(stderr, "\n");
}

static int check_vectors(uint32_t *sum)
{
    uint8_t d1[20], d256[32];
    int ok = 1;
    unsigned v;

    for (v = 0; v < 3; v++) {
        const uint8_t *m = (const uint8_t *)vectors[v].msg;
        size_t len = strlen(vectors[v].msg);
        sha1(m, len, d1);
        sha256(m, len, d256);
        if (!digest_matches(d1, vectors[v].sha1, 5)) {
            fprintf(stderr, "FAIL: SHA-1 test vector %u\n", v);
            print_digest("  got", d1, 20);
            ok = 0;
        }
        if (!digest_matches(d256, vectors[v].sha256, 8)) {
            fprintf(stderr, "FAIL: SHA-256 test vector %u\n", v);
            print_digest("  got", d256, 32);
            ok = 0;
        }
        *sum = checksum_digest(*sum, d1, 20);
        *sum = checksum_digest(*sum, d256, 32);
    }
    return ok;
}

static void fill_buffer(uint8_t *buf, size_t len, uint32_t seed)
{
    size_t i;
    uint32_t x = seed;
    for (i = 0; i < len; i++) {
        x = x * 1664525u + 1013904223u;
        buf[i] = (uint8_t)(x >> 24);
    }
}

/* Hash buf in chunks of varying size (1, 2, 3, ... 70 bytes, repeating). */
static int check_streaming(const uint8_t *buf, size_t len, uint32_t *sum)
{
    sha1_ctx c1;
    sha256_ctx c256;
    uint8_t a1[20], a256[32], b1[20], b256[32];
    size_t pos = 0, chunk = 1;

    sha1_init(&c1);
    sha256_init(&c256);
    while (pos < len) {
        size_t n = chunk;
        if (n > len - pos)
            n = len - pos;
        sha1_update(&c1, buf + pos, n);
        sha256_update(&c256, buf + pos, n);
        pos += n;
        chunk = chunk % 70u + 1u;
    }
    sha1_final(&c1, a1);
    sha256_final(&c256, a256);

    sha1(buf, len, b1);
    sha256(buf, len, b256);
    *sum = checksum_digest(*sum, a1, 20);
    *sum = checksum_digest(*sum, a256, 32);
    if (memcmp(a1, b1, 20) != 0 || memcmp(a256, b256, 32) != 0) {
        fprintf(stderr, "FAIL: streaming digest differs from one-shot digest\n");
        return 0;
    }
    return 1;
}

/* Iterated hashing: each round hashes the buffer (and a prefix of it whose
 * length varies per round, exercising every padding case), then mixes the
 * digests back into the buffer. */
static void iterate_hashes(uint8_t *buf, size_t len, int rounds, uint32_t *sum)
{
    uint8_t d1[20], d256[32];
    int r;
    size_t i;

    for (r = 0; r < rounds; r++) {
        sha256(buf, len, d256);
        sha1(buf, len, d1);
        *sum = checksum_digest(*sum, d256, 32);
        *sum = checksum_digest(*sum, d1, 20);
        sha256(buf, 55u + (size_t)r, d256);
        *sum = checksum_digest(*sum, d256, 32);
        for (i = 0; i < len; i++)
            buf[i] = (uint8_t)(buf[i] ^ d256[i % 32u] ^ (uint8_t)(d1[i % 20u] + (uint8_t)r));
    }
}

int main(void)
{
    static uint8_t buf[DATA_LEN];
    uint32_t sum = 0x12345678u;
    int ok = 1;

    if (!check_vectors(&sum))
        ok = 0;

    fill_buffer(buf, DATA_LEN, 0x5eed1234u);
    if (!check_streaming(buf, DATA_LEN - 17u, &sum))
        ok = 0;
    iterate_hashes(buf, DATA_LEN, ROUNDS, &sum);

    printf("checksum %08x\n", sum);
    if (sum != EXPECTED_CHECKSUM) {
        fprintf(stderr, "FAIL: checksum %08x, expected %08x\n", sum, EXPECTED_CHECKSUM);
        ok = 0;
    }
    return ok ? 0 : 1;
}
