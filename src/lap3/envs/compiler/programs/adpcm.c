/*
 * adpcm.c - IMA ADPCM (4-bit) encoder and decoder.
 *
 * What it computes:
 *   A fixed 16-bit PCM test signal of 6144 samples is synthesised in
 *   integer arithmetic: two sine tones produced by Minsky's integer
 *   rotation recurrence plus LCG noise, a swept tone (chirp), a square
 *   wave, a stretch of silence and low-pass filtered LCG noise.  The
 *   signal is encoded with the IMA ADPCM algorithm (89-entry step-size
 *   table, 16-entry index-adjustment table, 4-bit codes packed two per
 *   byte, first sample in the high nibble) and decoded again.
 *   Checks performed:
 *     - the decoder reproduces, sample for sample, the predictor values
 *       tracked inside the encoder, and both end in the same state;
 *     - no predictor saturation occurs for this signal, and therefore
 *       re-encoding the decoded signal and decoding it once more gives
 *       the decoded signal back exactly (transcoding is idempotent);
 *     - the reconstruction error energy of every non-silent segment is
 *       below its signal energy by a per-segment margin;
 *     - a 32-bit checksum over the packed codes, the decoded samples and
 *       the final coder state equals the expected constant.
 *
 * Reference: Interactive Multimedia Association, "Recommended Practices
 *   for Enhancing Digital Audio Compatibility in Multimedia Systems",
 *   revision 3.00, 1992 (IMA/DVI ADPCM step-size and index tables and
 *   the reference encoder/decoder algorithm).
 *
 * Test vector: there is no official IMA ADPCM bit-exact vector; the
 *   encoder and decoder output for this signal was cross-checked during
 *   development against an independent IMA/DVI ADPCM implementation
 *   (CPython's audioop.lin2adpcm / adpcm2lin, same nibble order), and the
 *   result is pinned by EXPECTED_CHECKSUM.
 *
 * Output: one line "checksum xxxxxxxx"; exit status 0 only if all checks
 * pass and the checksum is as expected.
 *
 * Written for lap3; named after the CHStone program of the same name.
 */
#include <stdio.h>
#include <stdint.h>
#include <string.h>
#include <stdlib.h>

#define NUM_SAMPLES 6144
#define NUM_SEGMENTS 5
#define SILENT_SEGMENT 3
#define EXPECTED_CHECKSUM 0x636774dau

static const int32_t step_table[89] = {
    7,     8,     9,     10,    11,    12,    13,    14,    16,    17,
    19,    21,    23,    25,    28,    31,    34,    37,    41,    45,
    50,    55,    60,    66,    73,    80,    88,    97,    107,   118,
    130,   143,   157,   173,   190,   209,   230,   253,   279,   307,
    337,   371,   408,   449,   494,   544,   598,   658,   724,   796,
    876,   963,   1060,  1166,  1282,  1411,  1552,  1707,  1878,  2066,
    2272,  2499,  2749,  3024,  3327,  3660,  4026,  4428,  4871,  5358,
    5894,  6484,  7132,  7845,  8630,  9493,  10442, 11487, 12635, 13899,
    15289, 16818, 18500, 20350, 22385, 24623, 27086, 29794, 32767
};

static const int index_table[16] = {
    -1, -1, -1, -1, 2, 4, 6, 8,
    -1, -1, -1, -1, 2, 4, 6, 8
};

/* Segment boundaries of the test signal (start indices, then the end). */
static const int segment_start[NUM_SEGMENTS + 1] = {
    0, 2048, 3584, 4352, 4864, NUM_SAMPLES
};

/* Minimum signal-to-error energy ratio per segment, as a power of two
   (about 3 dB per step); the square wave is the hardest case for ADPCM
   because of its slew-rate limit. */
static const unsigned min_snr_shift[NUM_SEGMENTS] = { 6, 9, 1, 0, 5 };

typedef struct {
    int32_t valpred; /* predicted sample value */
    int index;       /* index into step_table */
    int clamps;      /* number of times the predictor saturated */
} adpcm_state;

typedef struct {
    int32_t x, y; /* rotation state */
    int32_t e;    /* angle in units of 2^-12 radian (approximately) */
} oscillator;

/* ---- helpers ---- */

/* floor(v / 2^k) without relying on signed right shifts. */
static int32_t asr_floor(int32_t v, unsigned k)
{
    if (v >= 0)
        return (int32_t)((uint32_t)v >> k);
    return -(int32_t)((uint32_t)(-(v + 1)) >> k) - 1;
}

static int32_t clamp_i32(int32_t v, int32_t lo, int32_t hi)
{
    if (v < lo)
        return lo;
    if (v > hi)
        return hi;
    return v;
}

static uint32_t lcg_state;

static uint32_t lcg_next(void)
{
    lcg_state = lcg_state * 1664525u + 1013904223u;
    return lcg_state;
}

/* Uniform noise in [-amp, amp), amp <= 2^15. */
static int32_t noise(int32_t amp)
{
    uint32_t r = lcg_next() >> 16; /* 0 .. 65535 */
    return (int32_t)((r * (uint32_t)(2 * amp)) >> 16) - amp;
}

static void osc_init(oscillator *o, int32_t amplitude, int32_t e)
{
    o->x = amplitude;
    o->y = 0;
    o->e = e;
}

/* One step of Minsky's circle algorithm: x -= e*y, y += e*x (new x). */
static int32_t osc_step(oscillator *o)
{
    o->x -= asr_floor(o->e * o->y, 12);
    o->y += asr_floor(o->e * o->x, 12);
    return o->x;
}

/* ---- test signal ---- */

static void generate_signal(int16_t *pcm)
{
    oscillator a, b, c;
    int32_t lp = 0;
    int n;

    lcg_state = 0x1234abcdu;
    osc_init(&a, 9000, 201);
    osc_init(&b, 5000, 1403);
    osc_init(&c, 12000, 40);

    for (n = 0; n < NUM_SAMPLES; n++) {
        int32_t v;
        if (n < segment_start[1]) {
            /* two tones plus a little noise */
            v = osc_step(&a) + osc_step(&b) + noise(256);
        } else if (n < segment_start[2]) {
            /* chirp: rotation angle grows every 4 samples */
            if ((n & 3) == 0 && c.e < 1500)
                c.e += 3;
            v = osc_step(&c);
        } else if (n < segment_start[3]) {
            /* square wave, period 128 */
            v = ((n >> 6) & 1) ? 20000 : -20000;
        } else if (n < segment_start[4]) {
            v = 0;
        } else {
            /* one-pole low-pass filtered white noise */
            lp += asr_floor(noise(16000) - lp, 2);
            v = lp;
        }
        pcm[n] = (int16_t)clamp_i32(v, -24000, 24000);
    }
}

/* ---- IMA ADPCM ---- */

static void adpcm_reset(adpcm_state *st)
{
    st->valpred = 0;
    st->index = 0;
    st->clamps = 0;
}

/* Add the quantised difference to the predictor and adapt the step. */
static void adpcm_update(adpcm_state *st, int code, int32_t vpdiff)
{
    int32_t v;
    int idx;

    if (code & 8)
        v = st->valpred - vpdiff;
    else
        v = st->valpred + vpdiff;
    if (v > 32767 || v < -32768) {
        st->clamps++;
        v = clamp_i32(v, -32768, 32767);
    }
    st->valpred = v;

    idx = st->index + index_table[code];
    if (idx < 0)
        idx = 0;
    if (idx > 88)
        idx = 88;
    st->index = idx;
}

static int adpcm_encode_sample(adpcm_state *st, int32_t sample)
{
    int32_t step = step_table[st->index];
    int32_t diff = sample - st->valpred;
    int32_t vpdiff = step >> 3;
    int code = 0;

    if (diff < 0) {
        code = 8;
        diff = -diff;
    }
    if (diff >= step) {
        code |= 4;
        diff -= step;
        vpdiff += step;
    }
    step >>= 1;
    if (diff >= step) {
        code |= 2;
        diff -= step;
        vpdiff += step;
    }
    step >>= 1;
    if (diff >= step) {
        code |= 1;
        vpdiff += step;
    }
    adpcm_update(st, code, vpdiff);
    return code;
}

static int32_t adpcm_decode_sample(adpcm_state *st, int code)
{
    int32_t step = step_table[st->index];
    int32_t vpdiff = step >> 3;

    if (code & 4)
        vpdiff += step;
    if (code & 2)
        vpdiff += step >> 1;
    if (code & 1)
        vpdiff += step >> 2;
    adpcm_update(st, code, vpdiff);
    return st->valpred;
}

/* Encode n samples (n even) into n/2 bytes; optionally record the
   encoder's predictor after each sample. */
static void adpcm_encode(adpcm_state *st, const int16_t *pcm, int n,
                         uint8_t *out, int16_t *pred)
{
    int i, hi, lo;
    for (i = 0; i < n; i += 2) {
        hi = adpcm_encode_sample(st, pcm[i]);
        if (pred)
            pred[i] = (int16_t)st->valpred;
        lo = adpcm_encode_sample(st, pcm[i + 1]);
        if (pred)
            pred[i + 1] = (int16_t)st->valpred;
        out[i / 2] = (uint8_t)((hi << 4) | lo);
    }
}

static void adpcm_decode(adpcm_state *st, const uint8_t *in, int n,
                         int16_t *pcm)
{
    int i;
    for (i = 0; i < n; i += 2) {
        int byte = in[i / 2];
        pcm[i] = (int16_t)adpcm_decode_sample(st, (byte >> 4) & 15);
        pcm[i + 1] = (int16_t)adpcm_decode_sample(st, byte & 15);
    }
}

/* ---- checks ---- */

static int first_difference(const int16_t *a, const int16_t *b, int n)
{
    int i;
    for (i = 0; i < n; i++)
        if (a[i] != b[i])
            return i;
    return -1;
}

/* Require error energy * 2^shift < signal energy over [lo, hi). */
static int check_snr(const int16_t *ref, const int16_t *dec, int lo, int hi,
                     unsigned shift)
{
    uint64_t sig = 0, err = 0;
    int i;
    for (i = lo; i < hi; i++) {
        int32_t d = (int32_t)ref[i] - (int32_t)dec[i];
        sig += (uint64_t)((int64_t)ref[i] * ref[i]);
        err += (uint64_t)((int64_t)d * d);
    }
    return (err << shift) <= sig;
}

static uint32_t crc_table[256];

static void crc_init(void)
{
    uint32_t i;
    int k;
    for (i = 0; i < 256; i++) {
        uint32_t c = i;
        for (k = 0; k < 8; k++)
            c = (c & 1u) ? (c >> 1) ^ 0xedb88320u : c >> 1;
        crc_table[i] = c;
    }
}

static uint32_t crc_bytes(uint32_t crc, const uint8_t *p, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++)
        crc = crc_table[(crc ^ p[i]) & 0xffu] ^ (crc >> 8);
    return crc;
}

static uint32_t crc_samples(uint32_t crc, const int16_t *s, int n)
{
    int i;
    for (i = 0; i < n; i++) {
        uint16_t u = (uint16_t)s[i];
        uint8_t b[2];
        b[0] = (uint8_t)(u & 0xffu);
        b[1] = (uint8_t)(u >> 8);
        crc = crc_bytes(crc, b, 2);
    }
    return crc;
}

static int16_t pcm[NUM_SAMPLES];
static int16_t enc_pred[NUM_SAMPLES];
static int16_t decoded[NUM_SAMPLES];
static int16_t redecoded[NUM_SAMPLES];
static uint8_t codes[NUM_SAMPLES / 2];
static uint8_t recodes[NUM_SAMPLES / 2];

int main(void)
{
    adpcm_state enc, dec, enc2, dec2;
    uint32_t crc;
    uint8_t tail[3];
    int ok = 1;
    int pos, s;

    generate_signal(pcm);

    adpcm_reset(&enc);
    adpcm_encode(&enc, pcm, NUM_SAMPLES, codes, enc_pred);
    adpcm_reset(&dec);
    adpcm_decode(&dec, codes, NUM_SAMPLES, decoded);

    pos = first_difference(enc_pred, decoded, NUM_SAMPLES);
    if (pos >= 0) {
        fprintf(stderr, "decoder diverges from encoder at sample %d\n", pos);
        ok = 0;
    }
    if (enc.valpred != dec.valpred || enc.index != dec.index) {
        fprintf(stderr, "encoder and decoder end in different states\n");
        ok = 0;
    }
    if (enc.clamps != 0 || dec.clamps != 0) {
        fprintf(stderr, "unexpected predictor saturation\n");
        ok = 0;
    }

    /* transcoding the decoded signal must reproduce it exactly */
    adpcm_reset(&enc2);
    adpcm_encode(&enc2, decoded, NUM_SAMPLES, recodes, NULL);
    adpcm_reset(&dec2);
    adpcm_decode(&dec2, recodes, NUM_SAMPLES, redecoded);
    pos = first_difference(decoded, redecoded, NUM_SAMPLES);
    if (pos >= 0) {
        fprintf(stderr, "re-encoding changed sample %d\n", pos);
        ok = 0;
    }

    for (s = 0; s < NUM_SEGMENTS; s++) {
        if (s == SILENT_SEGMENT)
            continue; /* no signal energy to compare with */
        if (!check_snr(pcm, decoded, segment_start[s], segment_start[s + 1],
                       min_snr_shift[s])) {
            fprintf(stderr, "segment %d: reconstruction error too large\n", s);
            ok = 0;
        }
    }

    crc_init();
    crc = 0xffffffffu;
    crc = crc_bytes(crc, codes, sizeof codes);
    crc = crc_samples(crc, decoded, NUM_SAMPLES);
    tail[0] = (uint8_t)((uint32_t)dec.valpred & 0xffu);
    tail[1] = (uint8_t)(((uint32_t)dec.valpred >> 8) & 0xffu);
    tail[2] = (uint8_t)dec.index;
    crc = crc_bytes(crc, tail, 3);
    crc ^= 0xffffffffu;

    printf("checksum %08x\n", (unsigned)crc);
    if (crc != EXPECTED_CHECKSUM) {
        fprintf(stderr, "checksum mismatch: expected %08x\n",
                (unsigned)EXPECTED_CHECKSUM);
        ok = 0;
    }
    return ok ? 0 : 1;
}
