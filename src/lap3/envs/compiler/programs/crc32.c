/*
 * crc32.c - checksums of data: CRC-32, Adler-32 and Fletcher-16.
 *
 * Computes the CRC-32 of IEEE 802.3 (reflected, polynomial 0xEDB88320,
 * initial value and final XOR 0xFFFFFFFF) in three ways:
 *   - bit by bit, shifting one bit of the message at a time,
 *   - byte by byte with a 256-entry table generated at start-up from the
 *     bitwise routine,
 *   - four bytes at a time with slicing-by-4 tables derived from the
 *     byte table,
 * together with the Adler-32 checksum (sums modulo 65521, reduction
 * deferred over blocks of at most 5552 bytes) and a Fletcher-16 checksum
 * (two running sums modulo 255).
 *
 * The program first verifies the standard check values:
 *   CRC-32("123456789")                                   = 0xcbf43926
 *   CRC-32("The quick brown fox jumps over the lazy dog") = 0x414fa339
 *   CRC-32("")                                            = 0x00000000
 *   Adler-32("Wikipedia")                                 = 0x11e60398
 *   Adler-32("")                                          = 0x00000001
 *   Fletcher-16("abcde")                                  = 0xc8f0
 *   Fletcher-16("abcdef")                                 = 0x2057
 *   Fletcher-16("abcdefgh")                               = 0x0627
 * Then it fills a 3 KB buffer from a small linear congruential generator,
 * cuts it into chunks of varying length and offset (two passes with
 * different cuttings), and checks on every chunk that
 *   - the three CRC-32 methods agree,
 *   - the CRC of the chunk followed by its own CRC (little-endian) equals
 *     the CRC-32 residue constant 0x2144df1c,
 *   - the Adler-32 computed in one call equals the one computed with a
 *     small reduction block,
 * and that the CRCs and Adler-32 values chained chunk by chunk equal those
 * of the whole buffer.  All results are folded into one 32-bit checksum
 * that is compared with the expected value.
 *
 * References: ISO 3309 / ITU-T V.42 / IEEE 802.3 CRC-32; RFC 1950 (ZLIB
 * Compressed Data Format Specification), section 8.2, Adler-32;
 * J. G. Fletcher, "An Arithmetic Checksum for Serial Transmissions",
 * IEEE Transactions on Communications 30(1), 1982.
 *
 * Written for lap3. Not part of the nine-program table: held out for choosing settings (docs/tasks.md §10).
 */
#include <stdio.h>
#include <stdint.h>
#include <string.h>
#include <stdlib.h>

#define CRC_POLY 0xedb88320u
#define CRC_RESIDUE 0x2144df1cu
#define ADLER_MOD 65521u
#define ADLER_NMAX 5552u
#define BUF_SIZE 3072u
#define MAX_CHUNK 300u
#define PASSES 2
#define EXPECTED_CHECKSUM 0xfc4d8f9du

static uint32_t crc_table[256];
static uint32_t slice_table[4][256];
static unsigned char buffer[BUF_SIZE];
static uint32_t lcg_state;

static uint32_t lcg_next(void)
{
    lcg_state = lcg_state * 1664525u + 1013904223u;
    return lcg_state >> 8;
}

/* ---- CRC-32, bit by bit ---- */

static uint32_t crc_bitwise_update(uint32_t crc, const unsigned char *p,
                                   size_t len)
{
    size_t i;
    int k;
    for (i = 0; i < len; i++) {
        crc ^= (uint32_t)p[i];
        for (k = 0; k < 8; k++) {
            if (crc & 1u)
                crc = (crc >> 1) ^ CRC_POLY;
            else
                crc >>= 1;
        }
    }
    return crc;
}

static uint32_t crc_bitwise(const unsigned char *p, size_t len)
{
    return crc_bitwise_update(0xffffffffu, p, len) ^ 0xffffffffu;
}

/* ---- CRC-32, one table lookup per byte ---- */

static void make_crc_table(void)
{
    unsigned n;
    for (n = 0; n < 256u; n++) {
        unsigned char b = (unsigned char)n;
        /* one byte through the bitwise routine, starting from zero */
        crc_table[n] = crc_bitwise_update(0u, &b, 1);
    }
}

static uint32_t crc_table_update(uint32_t crc, const unsigned char *p,
                                 size_t len)
{
    while (len > 0) {
        crc = crc_table[(crc ^ (uint32_t)*p) & 0xffu] ^ (crc >> 8);
        p++;
        len--;
    }
    return crc;
}

static uint32_t crc_bytewise(const unsigned char *p, size_t len)
{
    return crc_table_update(0xffffffffu, p, len) ^ 0xffffffffu;
}

/* ---- CRC-32, slicing-by-4 ---- */

static void make_slice_tables(void)
{
    unsigned n, k;
    for (n = 0; n < 256u; n++)
        slice_table[0][n] = crc_table[n];
    for (k = 1; k < 4u; k++) {
        for (n = 0; n < 256u; n++) {
            uint32_t c = slice_table[k - 1][n];
            slice_table[k][n] = (c >> 8) ^ crc_table[c & 0xffu];
        }
    }
}

static uint32_t load_le32(const unsigned char *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16)
           | ((uint32_t)p[3] << 24);
}

static uint32_t crc_slice4_update(uint32_t crc, const unsigned char *p,
                                  size_t len)
{
    while (len >= 4) {
        crc ^= load_le32(p);
        crc = slice_table[3][crc & 0xffu]
              ^ slice_table[2][(crc >> 8) & 0xffu]
              ^ slice_table[1][(crc >> 16) & 0xffu]
              ^ slice_table[0][crc >> 24];
        p += 4;
        len -= 4;
    }
    return crc_table_update(crc, p, len);
}

static uint32_t crc_slice4(const unsigned char *p, size_t len)
{
    return crc_slice4_update(0xffffffffu, p, len) ^ 0xffffffffu;
}

/* ---- Adler-32 (RFC 1950) ---- */

static uint32_t adler32_update(uint32_t adler, const unsigned char *p,
                               size_t len, size_t block)
{
    uint32_t a = adler & 0xffffu;
    uint32_t b = adler >> 16;
    while (len > 0) {
        size_t n = len < block ? len : block;
        len -= n;
        while (n > 0) {
            a += *p++;
            b += a;
            n--;
        }
        a %= ADLER_MOD;
        b %= ADLER_MOD;
    }
    return (b << 16) | a;
}

static uint32_t adler32(const unsigned char *p, size_t len)
{
    return adler32_update(1u, p, len, ADLER_NMAX);
}

/* ---- Fletcher-16 ---- */

static uint32_t fletcher16(const unsigned char *p, size_t len)
{
    uint32_t s1 = 0, s2 = 0;
    size_t i;
    for (i = 0; i < len; i++) {
        s1 = (s1 + p[i]) % 255u;
        s2 = (s2 + s1) % 255u;
    }
    return (s2 << 8) | s1;
}

/* ---- helpers ---- */

static uint32_t mix(uint32_t h, uint32_t x)
{
    h ^= x;
    h *= 16777619u;
    h ^= h >> 15;
    return h;
}

static void fill_buffer(uint32_t seed)
{
    size_t i;
    lcg_state = seed;
    for (i = 0; i < BUF_SIZE; i++) {
        uint32_t r = lcg_next();
        /* some runs of repeated bytes and some text-like bytes */
        if ((r & 0x70u) == 0u && i > 0)
            buffer[i] = buffer[i - 1];
        else if ((r & 0x300u) == 0u)
            buffer[i] = (unsigned char)('a' + (r >> 12) % 26u);
        else
            buffer[i] = (unsigned char)(r >> 16);
    }
}

struct crc_vector {
    const char *text;
    uint32_t crc;
};

struct sum_vector {
    const char *text;
    uint32_t value;
};

static const struct crc_vector crc_vectors[] = {
    { "123456789", 0xcbf43926u },
    { "The quick brown fox jumps over the lazy dog", 0x414fa339u },
    { "", 0x00000000u }
};

static const struct sum_vector adler_vectors[] = {
    { "Wikipedia", 0x11e60398u },
    { "", 0x00000001u }
};

static const struct sum_vector fletcher_vectors[] = {
    { "abcde", 0xc8f0u },
    { "abcdef", 0x2057u },
    { "abcdefgh", 0x0627u }
};

static int check_vectors(void)
{
    int failures = 0;
    size_t i;
    for (i = 0; i < sizeof crc_vectors / sizeof crc_vectors[0]; i++) {
        const unsigned char *p = (const unsigned char *)crc_vectors[i].text;
        size_t len = strlen(crc_vectors[i].text);
        uint32_t want = crc_vectors[i].crc;
        uint32_t c1 = crc_bitwise(p, len);
        uint32_t c2 = crc_bytewise(p, len);
        uint32_t c3 = crc_slice4(p, len);
        if (c1 != want || c2 != want || c3 != want) {
            fprintf(stderr, "crc32(\"%s\"): got %08x %08x %08x, want %08x\n",
                    crc_vectors[i].text, c1, c2, c3, want);
            failures++;
        }
    }
    for (i = 0; i < sizeof adler_vectors / sizeof adler_vectors[0]; i++) {
        const unsigned char *p = (const unsigned char *)adler_vectors[i].text;
        uint32_t got = adler32(p, strlen(adler_vectors[i].text));
        if (got != adler_vectors[i].value) {
            fprintf(stderr, "adler32(\"%s\"): got %08x, want %08x\n",
                    adler_vectors[i].text, got, adler_vectors[i].value);
            failures++;
        }
    }
    for (i = 0; i < sizeof fletcher_vectors / sizeof fletcher_vectors[0];
         i++) {
        const unsigned char *p =
            (const unsigned char *)fletcher_vectors[i].text;
        uint32_t got = fletcher16(p, strlen(fletcher_vectors[i].text));
        if (got != fletcher_vectors[i].value) {
            fprintf(stderr, "fletcher16(\"%s\"): got %04x, want %04x\n",
                    fletcher_vectors[i].text, got, fletcher_vectors[i].value);
            failures++;
        }
    }
    return failures;
}

/* CRC of (chunk || its CRC in little-endian order) is a fixed residue */
static int residue_ok(const unsigned char *p, size_t len, uint32_t crc)
{
    unsigned char tail[4];
    uint32_t c;
    tail[0] = (unsigned char)(crc & 0xffu);
    tail[1] = (unsigned char)((crc >> 8) & 0xffu);
    tail[2] = (unsigned char)((crc >> 16) & 0xffu);
    tail[3] = (unsigned char)(crc >> 24);
    c = crc_table_update(0xffffffffu, p, len);
    c = crc_table_update(c, tail, 4) ^ 0xffffffffu;
    return c == CRC_RESIDUE;
}

static int checksum_pass(int pass, uint32_t *sum)
{
    int failures = 0;
    size_t off = 0;
    unsigned chunk = 0;
    uint32_t run_bit = 0xffffffffu, run_tab = 0xffffffffu;
    uint32_t run_slice = 0xffffffffu, run_adler = 1u;
    uint32_t whole_crc, whole_adler;
    uint32_t h = *sum;

    while (off < BUF_SIZE) {
        size_t len = 1u + (size_t)(lcg_next() % MAX_CHUNK);
        const unsigned char *p = buffer + off;
        uint32_t c1, c2, c3, ad, ad_small, fl;
        if (len > BUF_SIZE - off)
            len = BUF_SIZE - off;

        c1 = crc_bitwise(p, len);
        c2 = crc_bytewise(p, len);
        c3 = crc_slice4(p, len);
        if (c1 != c2 || c1 != c3) {
            fprintf(stderr, "pass %d chunk %u: crc methods differ "
                    "(%08x %08x %08x)\n", pass, chunk, c1, c2, c3);
            failures++;
        }
        if (!residue_ok(p, len, c3)) {
            fprintf(stderr, "pass %d chunk %u: crc residue wrong\n",
                    pass, chunk);
            failures++;
        }

        ad = adler32(p, len);
        ad_small = adler32_update(1u, p, len, 7u + (size_t)pass * 16u);
        if (ad != ad_small) {
            fprintf(stderr, "pass %d chunk %u: adler32 blockings differ\n",
                    pass, chunk);
            failures++;
        }
        fl = fletcher16(p, len);

        run_bit = crc_bitwise_update(run_bit, p, len);
        run_tab = crc_table_update(run_tab, p, len);
        run_slice = crc_slice4_update(run_slice, p, len);
        run_adler = adler32_update(run_adler, p, len, ADLER_NMAX);

        h = mix(h, (uint32_t)len);
        h = mix(h, c1);
        h = mix(h, ad);
        h = mix(h, fl);

        off += len;
        chunk++;
    }

    whole_crc = crc_slice4(buffer, BUF_SIZE);
    whole_adler = adler32(buffer, BUF_SIZE);
    run_bit ^= 0xffffffffu;
    run_tab ^= 0xffffffffu;
    run_slice ^= 0xffffffffu;
    if (run_bit != whole_crc || run_tab != whole_crc
        || run_slice != whole_crc) {
        fprintf(stderr, "pass %d: chained crc differs from whole-buffer crc\n",
                pass);
        failures++;
    }
    if (run_adler != whole_adler) {
        fprintf(stderr, "pass %d: chained adler32 differs\n", pass);
        failures++;
    }

    h = mix(h, chunk);
    h = mix(h, whole_crc);
    h = mix(h, whole_adler);
    h = mix(h, fletcher16(buffer, BUF_SIZE));
    *sum = h;
    return failures;
}

int main(void)
{
    uint32_t sum = 2166136261u;
    int failures = 0;
    int pass;
    unsigned n;

    make_crc_table();
    make_slice_tables();
    for (n = 0; n < 256u; n += 17u)
        sum = mix(sum, slice_table[n & 3u][n]);

    failures += check_vectors();

    for (pass = 0; pass < PASSES; pass++) {
        fill_buffer(12345u + (uint32_t)pass * 2654435761u);
        failures += checksum_pass(pass, &sum);
    }

    printf("checksum %08x\n", sum);
    if (sum != EXPECTED_CHECKSUM) {
        fprintf(stderr, "checksum mismatch: expected %08x\n",
                EXPECTED_CHECKSUM);
        failures++;
    }
    return failures == 0 ? 0 : 1;
}
