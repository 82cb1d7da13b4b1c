/*
 * mpeg2.c - parts of an MPEG-2 video decoder, in integer arithmetic.
 *
 * What it computes:
 *   A deterministic motion field (fixed 32-bit LCG: mostly smooth motion,
 *   sometimes a jump anywhere in the vector range) is first written into a
 *   bitstream by a small encoder, then decoded again:
 *   - a bit writer and an MSB-first bit reader over a byte buffer;
 *   - motion_code is coded with a variable-length code table of our own
 *     design in the spirit of ISO/IEC 13818-2 table B-10 (prefix code for
 *     |motion_code| = 0..16, sign bit after non-zero codes) and decoded
 *     bit by bit; then motion_residual (r_size = f_code - 1 bits), and the
 *     vector is reconstructed from its prediction PMV with the wrap-around
 *     of clause 7.6.3.1.  PMVs are reset at the start of each slice and by
 *     intra / non-motion-compensated macroblocks (7.6.3.4);
 *   - B-picture vector fields (176x144, forward / backward / bidirectional
 *     macroblocks, f_code 1..4 per direction and component), and
 *     P-picture vectors for 8x8 blocks of a 64x64 frame;
 *   - for each P-picture block, coefficients generated as run/level pairs
 *     in zig-zag scan order (scan of figure 7-2, built at start-up),
 *     |level| <= 300, and a separable fixed-point 8x8 inverse DCT:
 *     even/odd (Chen-style) decomposition of the 1-D IDCT with constants
 *     round(2048 * sqrt(2) * cos(k*pi/16)), rows with 11-bit input scale and
 *     8-bit output rounding, columns with 17-bit output rounding, clipped
 *     to [-256, 255]; signed right shifts go through an explicit
 *     floor-division helper;
 *   - half-pel motion-compensated prediction from the previous frame
 *     (clause 7.7 averaging, edge extension by clamping) plus the residual,
 *     saturated to [0, 255].
 *   Self-checks: the VLC table is a prefix code; the zig-zag table is a
 *   permutation matching figure 7-2; every decoded macroblock type and
 *   vector equals the encoded one and lies in the range of its f_code; the
 *   decoder consumes exactly the bits the encoder wrote; the fixed-point
 *   IDCT agrees within +-1 with a double-precision evaluation of the
 *   Annex A IDCT formula (cosines from a hard-coded table, no libm) on
 *   fixed test blocks (DC only, single basis functions, a saturating
 *   checkerboard) and on every 13th generated block.  A 32-bit checksum is
 *   taken over all decoded vectors, all IDCT outputs and the final frame.
 *
 * Reference: ISO/IEC 13818-2 (ITU-T H.262), "Generic coding of moving
 *   pictures and associated audio information: Video": 7.6.3.1 motion
 *   vector decoding, table B-10 (style of the VLC), figure 7-2 zig-zag
 *   scan, Annex A (IDCT definition); W.-H. Chen, C. H. Smith, S. C. Fralick,
 *   "A fast computational algorithm for the discrete cosine transform",
 *   IEEE Trans. Commun. 25(9), 1977 (even/odd decomposition).
 *
 * Published test vectors checked: none exist for this synthetic
 * bitstream; correctness is checked by the encode/decode round trip and
 * by the IDCT reference comparison above.
 *
 * Output: one line "checksum xxxxxxxx"; exit status 0 only if every check
 * passes and the checksum equals the expected constant below.
 *
 * Written for lap3; named after the CHStone program of the same name.
 */
#include <stdio.h>
#include <stdint.h>
#include <string.h>
#include <stdlib.h>

#define EXPECTED_CHECKSUM 0xac58886fu

#define STREAM_BYTES 2048u
#define MB_X 11          /* motion-vector field: 176x144 picture of 16x16 MBs */
#define MB_Y 9
#define NUM_MV_PICTURES 4
#define FRAME_W 64
#define FRAME_H 64
#define BLOCKS_X (FRAME_W / 8)
#define BLOCKS_Y (FRAME_H / 8)
#define NUM_PICTURES 2
#define CHECK_EVERY 13   /* reference-check every 13th generated block */
#define MAX_LEVEL 300    /* |coefficient| bound; keeps the IDCT within int32 */

/* ------------------------------------------------------------------ */
/* Deterministic input                                                 */
/* ------------------------------------------------------------------ */

static uint32_t lcg_state;

static uint32_t lcg_next(void)
{
    lcg_state = lcg_state * 1664525u + 1013904223u;
    return lcg_state;
}

/* Uniform-ish integer in [0, n), n > 0, from the high bits of the LCG. */
static int lcg_below(int n)
{
    return (int)((lcg_next() >> 8) % (uint32_t)n);
}

/* ------------------------------------------------------------------ */
/* Bit writer (used to build the test bitstream) and bit reader        */
/* ------------------------------------------------------------------ */

struct bitwriter {
    uint8_t *buf;
    uint32_t len;        /* bytes */
    uint32_t pos;        /* bits written (may exceed 8*len: overflow) */
};

static void put_bit(struct bitwriter *bw, unsigned bit)
{
    uint32_t byte = bw->pos >> 3;
    if (byte < bw->len) {
        uint8_t mask = (uint8_t)(0x80u >> (bw->pos & 7u));
        if (bit)
            bw->buf[byte] = (uint8_t)(bw->buf[byte] | mask);
        else
            bw->buf[byte] = (uint8_t)(bw->buf[byte] & (uint8_t)~mask);
    }
    bw->pos++;
}

static void put_bits(struct bitwriter *bw, unsigned value, unsigned n)
{
    while (n > 0) {
        n--;
        put_bit(bw, (value >> n) & 1u);
    }
}

struct bitreader {
    const uint8_t *buf;
    uint32_t len;        /* bytes */
    uint32_t pos;        /* bits consumed */
};

static unsigned get_bit(struct bitreader *br)
{
    uint32_t byte = br->pos >> 3;
    unsigned bit = 0;
    if (byte < br->len)
        bit = (br->buf[byte] >> (7u - (br->pos & 7u))) & 1u;
    br->pos++;   /* past the end, zero bits are read; main() checks this */
    return bit;
}

static unsigned get_bits(struct bitreader *br, unsigned n)
{
    unsigned v = 0, i;
    for (i = 0; i < n; i++)
        v = (v << 1) | get_bit(br);
    return v;
}

/* ------------------------------------------------------------------ */
/* Motion vectors (ISO/IEC 13818-2, 7.6.3.1)                          */
/* ------------------------------------------------------------------ */

struct vlc_entry {
    unsigned len;
    unsigned code;
};

/* VLC for |motion_code| = 0..16, indexed by magnitude; a prefix code of
 * our own shaped like table B-10 (lengths non-decreasing with the
 * magnitude, a sign bit follows every non-zero code).  The all-zero
 * 9-bit word is left unused, as an invalid code. */
#define MV_VLC_MAX_LEN 9
static const struct vlc_entry mv_table[17] = {
    { 1, 0x1 },   /*  0: 1         */
    { 2, 0x1 },   /*  1: 01        */
    { 3, 0x1 },   /*  2: 001       */
    { 4, 0x1 },   /*  3: 0001      */
    { 6, 0x3 },   /*  4: 000011    */
    { 7, 0x5 },   /*  5: 0000101   */
    { 7, 0x4 },   /*  6: 0000100   */
    { 7, 0x3 },   /*  7: 0000011   */
    { 8, 0x5 },   /*  8: 00000101  */
    { 8, 0x4 },   /*  9: 00000100  */
    { 9, 0x7 },   /* 10: 000000111 */
    { 9, 0x6 },   /* 11: 000000110 */
    { 9, 0x5 },   /* 12: 000000101 */
    { 9, 0x4 },   /* 13: 000000100 */
    { 9, 0x3 },   /* 14: 000000011 */
    { 9, 0x2 },   /* 15: 000000010 */
    { 9, 0x1 }    /* 16: 000000001 */
};

/* The table must be a prefix code sorted by length. */
static int check_mv_table(void)
{
    unsigned i, j;
    for (i = 0; i < 17; i++) {
        if (mv_table[i].len < 1 || mv_table[i].len > MV_VLC_MAX_LEN ||
            (mv_table[i].code >> mv_table[i].len) != 0)
            return 0;
        if (i > 0 && mv_table[i].len < mv_table[i - 1].len)
            return 0;
        for (j = 0; j < i; j++) {
            unsigned shift = mv_table[i].len - mv_table[j].len;
            if ((mv_table[i].code >> shift) == mv_table[j].code)
                return 0;   /* entry j is a prefix of entry i */
        }
    }
    return 1;
}

static void encode_motion_code(struct bitwriter *bw, int motion_code)
{
    int mag = motion_code < 0 ? -motion_code : motion_code;
    put_bits(bw, mv_table[mag].code, mv_table[mag].len);
    if (mag != 0)
        put_bit(bw, motion_code < 0);
}

/* Decodes motion_code bit by bit; returns it (-16..16), or sets *err. */
static int decode_motion_code(struct bitreader *br, int *err)
{
    unsigned code = 0, len = 0;
    int i;

    while (len < MV_VLC_MAX_LEN) {
        code = (code << 1) | get_bit(br);
        len++;
        for (i = 0; i < 17 && mv_table[i].len <= len; i++) {
            if (mv_table[i].len == len && mv_table[i].code == code) {
                if (i != 0 && get_bit(br))
                    return -i;
                return i;
            }
        }
    }
    *err = 1;
    return 0;
}

struct mv_range {
    int r_size, f, low, high, range;
};

static struct mv_range vector_range(int f_code)
{
    struct mv_range r;
    r.r_size = f_code - 1;
    r.f = 1 << r.r_size;
    r.high = 16 * r.f - 1;
    r.low = -16 * r.f;
    r.range = 32 * r.f;
    return r;
}

/* Encoder side of 7.6.3.1: codes target (in [low, high]) against *pmv. */
static void encode_vector_component(struct bitwriter *bw, int f_code, int *pmv, int target)
{
    struct mv_range r = vector_range(f_code);
    int delta = target - *pmv;
    int motion_code, residual = 0;

    if (delta < r.low)
        delta += r.range;
    if (delta > r.high)
        delta -= r.range;
    if (r.f == 1 || delta == 0) {
        motion_code = delta;
    } else {
        int mag = delta < 0 ? -delta : delta;
        motion_code = (mag + r.f - 1) / r.f;
        residual = mag - 1 - (motion_code - 1) * r.f;
        if (delta < 0)
            motion_code = -motion_code;
    }
    encode_motion_code(bw, motion_code);
    if (r.f != 1 && motion_code != 0)
        put_bits(bw, (unsigned)residual, (unsigned)r.r_size);
    *pmv = target;
}

/* Reconstructs one vector component from its prediction (7.6.3.1). */
static int decode_vector_component(struct bitreader *br, int f_code, int *pmv, int *err)
{
    struct mv_range r = vector_range(f_code);
    int motion_code = decode_motion_code(br, err);
    int delta, vector;

    if (r.f == 1 || motion_code == 0) {
        delta = motion_code;
    } else {
        int residual = (int)get_bits(br, (unsigned)r.r_size);
        int mag = motion_code < 0 ? -motion_code : motion_code;
        delta = (mag - 1) * r.f + residual + 1;
        if (motion_code < 0)
            delta = -delta;
    }
    vector = *pmv + delta;
    if (vector < r.low)
        vector += r.range;
    if (vector > r.high)
        vector -= r.range;
    if (vector < r.low || vector > r.high)
        *err = 1;
    *pmv = vector;
    return vector;
}

/* ------------------------------------------------------------------ */
/* Fixed-point IDCT                                                    */
/* ------------------------------------------------------------------ */

/* round(2048 * sqrt(2) * cos(k * pi / 16)); W4 = 2048. */
#define W1 2841
#define W2 2676
#define W3 2408
#define W4 2048
#define W5 1609
#define W6 1108
#define W7 565

/* floor(x / 2^n) without right-shifting a negative value. */
static int32_t floor_shift(int32_t x, unsigned n)
{
    if (x >= 0)
        return x >> n;
    return -(int32_t)((uint32_t)(-(x + 1)) >> n) - 1;
}

static int32_t clip(int32_t v, int32_t lo, int32_t hi)
{
    return v < lo ? lo : (v > hi ? hi : v);
}

/* Scaled 1-D IDCT: s[n] = sum_k a_k v[k] cos((2n+1)k pi/16), a_0 = 2048,
 * a_k = 2048 sqrt(2) (k > 0).  Even/odd decomposition. */
static void idct_1d(const int32_t v[8], int32_t s[8])
{
    int32_t a0 = W4 * (v[0] + v[4]);
    int32_t a1 = W4 * (v[0] - v[4]);
    int32_t b0 = W2 * v[2] + W6 * v[6];
    int32_t b1 = W6 * v[2] - W2 * v[6];
    int32_t e0 = a0 + b0, e3 = a0 - b0;
    int32_t e1 = a1 + b1, e2 = a1 - b1;
    int32_t o0 = W1 * v[1] + W3 * v[3] + W5 * v[5] + W7 * v[7];
    int32_t o1 = W3 * v[1] - W7 * v[3] - W1 * v[5] - W5 * v[7];
    int32_t o2 = W5 * v[1] - W1 * v[3] + W7 * v[5] + W3 * v[7];
    int32_t o3 = W7 * v[1] - W5 * v[3] + W3 * v[5] - W1 * v[7];

    s[0] = e0 + o0;
    s[7] = e0 - o0;
    s[1] = e1 + o1;
    s[6] = e1 - o1;
    s[2] = e2 + o2;
    s[5] = e2 - o2;
    s[3] = e3 + o3;
    s[4] = e3 - o3;
}

static int ac_all_zero(const int32_t *p, int stride)
{
    int k;
    for (k = 1; k < 8; k++)
        if (p[k * stride] != 0)
            return 0;
    return 1;
}

/* Row pass: output = 16 sqrt(2) times the exact 1-D IDCT, rounded. */
static void idct_row(int32_t *row)
{
    int32_t v[8], s[8];
    int n;

    if (ac_all_zero(row, 1)) {
        int32_t dc = row[0] * 8;   /* == floor((2048 * row[0] + 128) / 256) */
        for (n = 0; n < 8; n++)
            row[n] = dc;
        return;
    }
    for (n = 0; n < 8; n++)
        v[n] = row[n];
    idct_1d(v, s);
    for (n = 0; n < 8; n++)
        row[n] = floor_shift(s[n] + 128, 8);
}

/* Column pass: total scale 2^17 removed with rounding, clipped. */
static void idct_col(int32_t *col)
{
    int32_t v[8], s[8];
    int n;

    if (ac_all_zero(col, 8)) {
        int32_t dc = clip(floor_shift(col[0] + 32, 6), -256, 255);
        for (n = 0; n < 8; n++)
            col[8 * n] = dc;
        return;
    }
    for (n = 0; n < 8; n++)
        v[n] = col[8 * n];
    idct_1d(v, s);
    for (n = 0; n < 8; n++)
        col[8 * n] = clip(floor_shift(s[n] + 65536, 17), -256, 255);
}

/* In place, block[8*y + x]; input coefficients must satisfy |c| <= 300. */
static void idct_8x8(int32_t block[64])
{
    int i;
    for (i = 0; i < 8; i++)
        idct_row(block + 8 * i);
    for (i = 0; i < 8; i++)
        idct_col(block + i);
}

/* ------------------------------------------------------------------ */
/* Double-precision reference IDCT (Annex A formula, in two 1-D passes) */
/* ------------------------------------------------------------------ */

/* cos(j * pi / 16), j = 0..8 */
static const double cos16[9] = {
    1.0,
    0.98078528040323044913,
    0.92387953251128675613,
    0.83146961230254523708,
    0.70710678118654752440,
    0.55557023301960222474,
    0.38268343236508977173,
    0.19509032201612826785,
    0.0
};

static double basis[8][8];   /* basis[x][u] = C(u) cos((2x+1) u pi / 16) */

static double cos_pi16(int m)
{
    m %= 32;                       /* m >= 0 */
    if (m > 16)
        m = 32 - m;                /* cos(2 pi - t) = cos(t) */
    if (m > 8)
        return -cos16[16 - m];     /* cos(pi - t) = -cos(t) */
    return cos16[m];
}

static void init_basis(void)
{
    int x, u;
    for (x = 0; x < 8; x++)
        for (u = 0; u < 8; u++) {
            double c = cos_pi16((2 * x + 1) * u);
            basis[x][u] = u == 0 ? c * cos16[4] : c;
        }
}

static int32_t round_double(double d)
{
    if (d >= 0.0)
        return (int32_t)(d + 0.5);
    return -(int32_t)(-d + 0.5);
}

static void reference_idct(const int32_t in[64], int32_t out[64])
{
    double tmp[64];
    int x, y, k;

    /* rows: tmp[v][x] = 1/2 sum_u C(u) F(v,u) cos((2x+1) u pi / 16) */
    for (y = 0; y < 8; y++)
        for (x = 0; x < 8; x++) {
            double s = 0.0;
            for (k = 0; k < 8; k++)
                s += basis[x][k] * (double)in[8 * y + k];
            tmp[8 * y + x] = 0.5 * s;
        }
    /* columns */
    for (x = 0; x < 8; x++)
        for (y = 0; y < 8; y++) {
            double s = 0.0;
            for (k = 0; k < 8; k++)
                s += basis[y][k] * tmp[8 * k + x];
            out[8 * y + x] = clip(round_double(0.5 * s), -256, 255);
        }
}

/* Returns the largest |fixed - reference| over the block. */
static int32_t compare_idct(const int32_t coef[64])
{
    int32_t fixed[64], ref[64];
    int32_t worst = 0;
    int i;

    memcpy(fixed, coef, sizeof fixed);
    idct_8x8(fixed);
    reference_idct(coef, ref);
    for (i = 0; i < 64; i++) {
        int32_t d = fixed[i] - ref[i];
        if (d < 0)
            d = -d;
        if (d > worst)
            worst = d;
    }
    return worst;
}

/* ------------------------------------------------------------------ */
/* Coefficient generation in zig-zag order                             */
/* ------------------------------------------------------------------ */

static int zigzag[64];   /* scan position -> raster index */

static void init_zigzag(void)
{
    int s, r, k = 0;
    for (s = 0; s < 15; s++) {
        int rmin = s > 7 ? s - 7 : 0;
        int rmax = s < 7 ? s : 7;
        if (s & 1) {
            for (r = rmin; r <= rmax; r++)
                zigzag[k++] = 8 * r + (s - r);
        } else {
            for (r = rmax; r >= rmin; r--)
                zigzag[k++] = 8 * r + (s - r);
        }
    }
}

static int check_zigzag(void)
{
    int seen[64];
    int i;
    memset(seen, 0, sizeof seen);
    for (i = 0; i < 64; i++) {
        if (zigzag[i] < 0 || zigzag[i] > 63 || seen[zigzag[i]])
            return 0;
        seen[zigzag[i]] = 1;
    }
    /* a few entries of figure 7-2 */
    return zigzag[1] == 1 && zigzag[2] == 8 && zigzag[3] == 16 && zigzag[5] == 2 &&
           zigzag[19] == 33 && zigzag[35] == 56 && zigzag[62] == 62 && zigzag[63] == 63;
}

static void generate_coefficients(int32_t coef[64])
{
    int pos, n;

    for (n = 0; n < 64; n++)
        coef[n] = 0;
    coef[0] = lcg_below(2 * MAX_LEVEL + 1) - MAX_LEVEL;
    pos = 0;
    for (;;) {
        int run = lcg_below(8);
        int limit, level;
        pos += run + 1;
        if (pos > 63)
            break;
        limit = 160 / (1 + pos / 4) + 1;
        level = 1 + lcg_below(limit);
        if (lcg_next() & 0x80000000u)
            level = -level;
        coef[zigzag[pos]] = clip(level, -MAX_LEVEL, MAX_LEVEL);
    }
}

/* ------------------------------------------------------------------ */
/* Motion compensation and reconstruction                              */
/* ------------------------------------------------------------------ */

static int pixel_at(const uint8_t *frame, int x, int y)
{
    x = clip(x, 0, FRAME_W - 1);
    y = clip(y, 0, FRAME_H - 1);
    return frame[y * FRAME_W + x];
}

/* floor(v / 2) and v - 2*floor(v / 2) for half-pel vectors. */
static void split_half_pel(int v, int *integer, int *half)
{
    int q = v >= 0 ? v / 2 : -((1 - v) / 2);
    *integer = q;
    *half = v - 2 * q;
}

/* Sample of the half-pel prediction at integer position (px, py) of the
 * full-pel grid, hx/hy selecting horizontal/vertical interpolation.
 * fetch() clamps coordinates (edge extension); the caller uses it only
 * where the 9x9 source window leaves the frame. */
static int fetch(const uint8_t *ref, int px, int py, int hx, int hy)
{
    int a = pixel_at(ref, px, py);
    if (!hx && !hy)
        return a;
    if (hx && !hy)
        return (a + pixel_at(ref, px + 1, py) + 1) / 2;
    if (!hx && hy)
        return (a + pixel_at(ref, px, py + 1) + 1) / 2;
    return (a + pixel_at(ref, px + 1, py) + pixel_at(ref, px, py + 1) +
            pixel_at(ref, px + 1, py + 1) + 2) / 4;
}

static void predict_block(const uint8_t *ref, int bx, int by, int mvx, int mvy,
                          int32_t pred[64])
{
    int ix, hx, iy, hy, x, y, x0, y0;
    split_half_pel(mvx, &ix, &hx);
    split_half_pel(mvy, &iy, &hy);
    x0 = bx * 8 + ix;
    y0 = by * 8 + iy;

    if (x0 < 0 || y0 < 0 || x0 + 8 >= FRAME_W || y0 + 8 >= FRAME_H) {
        for (y = 0; y < 8; y++)
            for (x = 0; x < 8; x++)
                pred[8 * y + x] = fetch(ref, x0 + x, y0 + y, hx, hy);
        return;
    }
    /* window inside the frame: direct addressing */
    for (y = 0; y < 8; y++) {
        const uint8_t *p = ref + (y0 + y) * FRAME_W + x0;
        for (x = 0; x < 8; x++) {
            int v;
            if (hx && hy)
                v = (p[x] + p[x + 1] + p[x + FRAME_W] + p[x + FRAME_W + 1] + 2) / 4;
            else if (hx)
                v = (p[x] + p[x + 1] + 1) / 2;
            else if (hy)
                v = (p[x] + p[x + FRAME_W] + 1) / 2;
            else
                v = p[x];
            pred[8 * y + x] = v;
        }
    }
}

static void reconstruct_block(uint8_t *cur, int bx, int by, const int32_t pred[64],
                              const int32_t residual[64])
{
    int x, y;
    for (y = 0; y < 8; y++)
        for (x = 0; x < 8; x++)
            cur[(by * 8 + y) * FRAME_W + bx * 8 + x] =
                (uint8_t)clip(pred[8 * y + x] + residual[8 * y + x], 0, 255);
}

/* ------------------------------------------------------------------ */
/* Checks and driver                                                   */
/* ------------------------------------------------------------------ */

static uint32_t mix(uint32_t sum, int32_t v)
{
    return (sum ^ (uint32_t)v) * 0x01000193u + 0x9e3779b9u;
}

/* Fixed test blocks through the reference comparison. */
static int check_fixed_blocks(int32_t *worst)
{
    int32_t coef[64];
    int i, k, ok = 1;
    static const int positions[6] = { 0, 1, 9, 27, 36, 63 };

    for (k = 0; k < 6; k++) {
        int32_t d;
        for (i = 0; i < 64; i++)
            coef[i] = 0;
        coef[positions[k]] = k & 1 ? -MAX_LEVEL : MAX_LEVEL;
        d = compare_idct(coef);
        if (d > *worst)
            *worst = d;
        if (d > 1)
            ok = 0;
    }
    /* saturating checkerboard of +-300 */
    for (i = 0; i < 64; i++)
        coef[i] = ((i / 8 + i) & 1) ? -MAX_LEVEL : MAX_LEVEL;
    {
        int32_t d = compare_idct(coef);
        if (d > *worst)
            *worst = d;
        if (d > 1)
            ok = 0;
    }
    return ok;
}

static void init_frame(uint8_t *frame)
{
    int x, y;
    lcg_state = 0x13572468u;
    for (y = 0; y < FRAME_H; y++)
        for (x = 0; x < FRAME_W; x++)
            frame[y * FRAME_W + x] =
                (uint8_t)((x * 3 + y * 5 + (x * y) / 7 + lcg_below(16)) & 255);
}

/* ------------------------------------------------------------------ */
/* Test bitstream: generated motion, encoded, then decoded and compared */
/* ------------------------------------------------------------------ */

struct mb_info {
    unsigned type;        /* field: 0 intra, 1 fwd, 2 bwd, 3 both; blocks: 0/1 */
    int mv[2][2];         /* [direction][horizontal, vertical], half-pel */
};

static struct mb_info field_mbs[NUM_MV_PICTURES][MB_Y][MB_X];
static struct mb_info block_mbs[NUM_PICTURES][BLOCKS_Y][BLOCKS_X];

static int field_f_code(int picture, int s, int t)
{
    return 1 + (picture + 2 * t + s) % 4;
}

static int block_f_code(int picture, int t)
{
    return 1 + (picture + t) % 3;
}

/* Next target vector for one component: mostly a small change of the
 * previous one (smooth motion), sometimes a jump anywhere in range, so
 * that the wrap-around of 7.6.3.1 is exercised. */
static int next_target(int prev, int f_code)
{
    struct mv_range r = vector_range(f_code);
    if (lcg_below(4) == 0)
        return r.low + lcg_below(r.range);
    return clip(prev + lcg_below(2 * r.f + 1) - r.f, r.low, r.high);
}

/* Generates and encodes the B-picture vector fields and the P-picture
 * block vectors.  Encoder PMVs follow the same reset rules as the
 * decoder: at each slice (row) start and after intra / non-MC blocks. */
static void encode_stream(struct bitwriter *bw)
{
    int pic, x, y, s, t;
    int pmv[2][2], prev[2][2];

    lcg_state = 0x2468ace1u;
    for (pic = 0; pic < NUM_MV_PICTURES; pic++)
        for (y = 0; y < MB_Y; y++) {
            memset(pmv, 0, sizeof pmv);
            memset(prev, 0, sizeof prev);
            for (x = 0; x < MB_X; x++) {
                struct mb_info *mb = &field_mbs[pic][y][x];
                memset(mb, 0, sizeof *mb);
                mb->type = (unsigned)lcg_below(4);
                put_bits(bw, mb->type, 2);
                if (mb->type == 0) {
                    memset(pmv, 0, sizeof pmv);
                    continue;
                }
                for (s = 0; s < 2; s++) {
                    if (!(mb->type & (1u << s)))
                        continue;
                    for (t = 0; t < 2; t++) {
                        int f_code = field_f_code(pic, s, t);
                        prev[s][t] = next_target(prev[s][t], f_code);
                        mb->mv[s][t] = prev[s][t];
                        encode_vector_component(bw, f_code, &pmv[s][t], mb->mv[s][t]);
                    }
                }
            }
        }

    for (pic = 0; pic < NUM_PICTURES; pic++)
        for (y = 0; y < BLOCKS_Y; y++) {
            memset(pmv, 0, sizeof pmv);
            memset(prev, 0, sizeof prev);
            for (x = 0; x < BLOCKS_X; x++) {
                struct mb_info *mb = &block_mbs[pic][y][x];
                memset(mb, 0, sizeof *mb);
                mb->type = lcg_below(4) != 0;
                put_bit(bw, mb->type);
                if (!mb->type) {
                    memset(pmv, 0, sizeof pmv);
                    continue;
                }
                for (t = 0; t < 2; t++) {
                    int f_code = block_f_code(pic, t);
                    prev[0][t] = next_target(prev[0][t], f_code);
                    mb->mv[0][t] = prev[0][t];
                    encode_vector_component(bw, f_code, &pmv[0][t], mb->mv[0][t]);
                }
            }
        }
}

struct decode_stats {
    int errors;             /* VLC, range or mismatch failures */
    int idct_failures;      /* reference comparisons beyond +-1 */
    int32_t worst_error;
    int checked_blocks;
    int vectors;
};

/* B-picture motion-vector field: each macroblock has a 2-bit type (0 intra,
 * 1 forward, 2 backward, 3 bidirectional) followed by the vectors it uses.
 * PMV[s][t] (direction s, component t) are reset at each slice start and
 * by intra macroblocks (7.6.3.4). */
static uint32_t decode_mv_field(struct bitreader *br, int picture, uint32_t sum,
                                struct decode_stats *st)
{
    int pmv[2][2];
    int mv[2][2];
    int mbx, mby, s, t;

    for (mby = 0; mby < MB_Y; mby++) {
        for (s = 0; s < 2; s++)
            for (t = 0; t < 2; t++)
                pmv[s][t] = 0;
        for (mbx = 0; mbx < MB_X; mbx++) {
            const struct mb_info *expect = &field_mbs[picture][mby][mbx];
            unsigned type = get_bits(br, 2);
            for (s = 0; s < 2; s++)
                for (t = 0; t < 2; t++)
                    mv[s][t] = 0;
            if (type == 0) {
                for (s = 0; s < 2; s++)
                    for (t = 0; t < 2; t++)
                        pmv[s][t] = 0;
            } else {
                for (s = 0; s < 2; s++) {
                    if (!(type & (1u << s)))
                        continue;
                    for (t = 0; t < 2; t++)
                        mv[s][t] = decode_vector_component(br, field_f_code(picture, s, t),
                                                           &pmv[s][t], &st->errors);
                    st->vectors++;
                }
            }
            if (type != expect->type)
                st->errors++;
            sum = mix(sum, (int32_t)type);
            for (s = 0; s < 2; s++)
                for (t = 0; t < 2; t++) {
                    if (mv[s][t] != expect->mv[s][t])
                        st->errors++;
                    sum = mix(sum, mv[s][t]);
                }
        }
    }
    return sum;
}

/* P-picture: per 8x8 block a motion-compensation bit and a forward vector,
 * generated coefficients, IDCT, prediction and reconstruction. */
static uint32_t decode_picture(struct bitreader *br, const uint8_t *ref, uint8_t *cur,
                               int picture, uint32_t sum, struct decode_stats *st)
{
    int pmv[2] = { 0, 0 };
    int32_t coef[64], residual[64], pred[64];
    int bx, by, i;

    for (by = 0; by < BLOCKS_Y; by++) {
        pmv[0] = 0;              /* slice start resets the predictors */
        pmv[1] = 0;
        for (bx = 0; bx < BLOCKS_X; bx++) {
            const struct mb_info *expect = &block_mbs[picture][by][bx];
            int mvx = 0, mvy = 0;
            int block_no = (picture * BLOCKS_Y + by) * BLOCKS_X + bx;

            if (get_bit(br)) {   /* motion compensated */
                mvx = decode_vector_component(br, block_f_code(picture, 0), &pmv[0],
                                              &st->errors);
                mvy = decode_vector_component(br, block_f_code(picture, 1), &pmv[1],
                                              &st->errors);
                st->vectors++;
            } else {             /* no motion vector: PMVs reset (7.6.3.4) */
                pmv[0] = 0;
                pmv[1] = 0;
            }
            if (mvx != expect->mv[0][0] || mvy != expect->mv[0][1])
                st->errors++;
            sum = mix(sum, mvx);
            sum = mix(sum, mvy);

            lcg_state = 0x6d2b79f5u ^ ((uint32_t)block_no * 0x9e3779b9u);
            generate_coefficients(coef);
            memcpy(residual, coef, sizeof residual);
            idct_8x8(residual);
            if (block_no % CHECK_EVERY == 0) {
                int32_t d = compare_idct(coef);
                st->checked_blocks++;
                if (d > st->worst_error)
                    st->worst_error = d;
                if (d > 1)
                    st->idct_failures++;
            }
            for (i = 0; i < 64; i++)
                sum = mix(sum, residual[i]);

            predict_block(ref, bx, by, mvx, mvy, pred);
            reconstruct_block(cur, bx, by, pred, residual);
        }
    }
    return sum;
}

int main(void)
{
    static uint8_t stream[STREAM_BYTES];
    static uint8_t ref[FRAME_W * FRAME_H], cur[FRAME_W * FRAME_H];
    struct bitwriter bw;
    struct bitreader br;
    struct decode_stats st;
    uint32_t sum = 0x2545f491u;
    int ok = 1, pic, i;

    init_zigzag();
    init_basis();
    if (!check_zigzag()) {
        fprintf(stderr, "FAIL: zig-zag scan table\n");
        ok = 0;
    }
    if (!check_mv_table()) {
        fprintf(stderr, "FAIL: motion_code VLC table is not a sorted prefix code\n");
        ok = 0;
    }

    memset(&st, 0, sizeof st);
    if (!check_fixed_blocks(&st.worst_error)) {
        fprintf(stderr, "FAIL: IDCT of fixed test blocks differs from reference by > 1\n");
        ok = 0;
    }

    memset(stream, 0, sizeof stream);
    bw.buf = stream;
    bw.len = STREAM_BYTES;
    bw.pos = 0;
    encode_stream(&bw);
    if (bw.pos > 8u * STREAM_BYTES) {
        fprintf(stderr, "FAIL: bitstream buffer too small (%u bits)\n", (unsigned)bw.pos);
        ok = 0;
    }

    init_frame(ref);
    br.buf = stream;
    br.len = STREAM_BYTES;
    br.pos = 0;
    for (pic = 0; pic < NUM_MV_PICTURES; pic++)
        sum = decode_mv_field(&br, pic, sum, &st);
    for (pic = 0; pic < NUM_PICTURES; pic++) {
        sum = decode_picture(&br, ref, cur, pic, sum, &st);
        memcpy(ref, cur, sizeof ref);
    }
    for (i = 0; i < FRAME_W * FRAME_H; i++)
        sum = mix(sum, ref[i]);
    sum = mix(sum, (int32_t)br.pos);

    if (st.errors) {
        fprintf(stderr, "FAIL: %d motion vector decoding errors or mismatches\n", st.errors);
        ok = 0;
    }
    if (br.pos != bw.pos) {
        fprintf(stderr, "FAIL: decoder consumed %u bits, encoder wrote %u\n",
                (unsigned)br.pos, (unsigned)bw.pos);
        ok = 0;
    }
    if (st.idct_failures || st.checked_blocks == 0) {
        fprintf(stderr, "FAIL: IDCT differs from reference by > 1 on %d of %d blocks\n",
                st.idct_failures, st.checked_blocks);
        ok = 0;
    }

    printf("checksum %08x\n", sum);
    if (sum != EXPECTED_CHECKSUM) {
        fprintf(stderr, "FAIL: checksum %08x, expected %08x "
                "(vectors %d, bits %u, checked %d, worst %d)\n",
                sum, EXPECTED_CHECKSUM, st.vectors, (unsigned)br.pos, st.checked_blocks,
                (int)st.worst_error);
        ok = 0;
    }
    return ok ? 0 : 1;
}
