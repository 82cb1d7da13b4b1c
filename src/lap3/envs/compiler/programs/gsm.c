/*
 * gsm.c - GSM 06.10 full-rate style LPC analysis in 16/32-bit fixed point.
 *
 * For a sequence of frames of 160 16-bit samples of a deterministically
 * generated test signal (two triangle-wave partials plus pseudo-random noise,
 * with a different loudness in every frame, including a silent frame and
 * frames near full scale) the program performs the short-term LPC analysis
 * of the GSM full-rate encoder:
 *   - autocorrelation of the frame for lags 0..8, with the frame scaled down
 *     beforehand according to its peak amplitude so that the 32-bit sums
 *     cannot overflow,
 *   - the Schur recursion from the (normalised) autocorrelation to eight
 *     reflection coefficients,
 *   - conversion of the reflection coefficients to log-area ratios (the
 *     piecewise-linear approximation of the standard) and their
 *     quantisation/coding to 6, 6, 5, 5, 4, 4, 3, 3 bits,
 *   - decoding of the coded LARs, interpolation with the previous frame's
 *     LARs over the four sub-segments of the frame, conversion back to
 *     reflection coefficients, and
 *   - the eight-stage lattice short-term analysis filter producing the
 *     short-term residual (the filter state is kept across frames).
 * All arithmetic uses saturating fixed-point helper functions (add, sub,
 * mult, mult_r, L_mult, L_add, abs, norm, div) implemented without any
 * undefined behaviour (no signed overflow, no shifts of negative values).
 *
 * Self-checks: the autocorrelation is recomputed exactly with 64-bit
 * integers and must agree; every coded LAR must lie inside its code range;
 * and the lattice synthesis filter (the decoder's inverse filter), run on
 * the residual with the same coefficients and starting state, must
 * reconstruct the frame's input samples exactly in every frame in which the
 * analysis filter did not saturate.  A 32-bit checksum over the coded LARs
 * and the residual of all frames is compared with its expected value.
 *
 * Reference: ETSI GSM 06.10 (ETS 300 961), "Full rate speech transcoding",
 * sections on the LPC analysis (autocorrelation, Schur recursion,
 * transformation to log-area ratios, quantisation and coding, decoding,
 * interpolation) and the short-term analysis filter.
 *
 * Written for lap3; named after the CHStone program of the same name.
 */
#include <stdio.h>
#include <stdint.h>
#include <string.h>

#define FRAME 160
#define NFRAMES 8
#define ORDER 8
#define EXPECTED_CHECKSUM 0xfee31843u

#define MAX16 32767
#define MIN16 (-32768)

/* number of saturation events, in the spirit of the standard's overflow flag */
static uint32_t saturations;

/* ---- fixed-point helpers -------------------------------------------- */

static int16_t sat16(int32_t x)
{
    if (x > MAX16) {
        saturations++;
        return MAX16;
    }
    if (x < MIN16) {
        saturations++;
        return MIN16;
    }
    return (int16_t)x;
}

static int32_t sat32(int64_t x)
{
    if (x > INT32_MAX) {
        saturations++;
        return INT32_MAX;
    }
    if (x < INT32_MIN) {
        saturations++;
        return INT32_MIN;
    }
    return (int32_t)x;
}

/* arithmetic shift right (floor division by 2^n) without shifting a
   negative value */
static int32_t asr32(int32_t x, int n)
{
    if (x >= 0)
        return x >> n;
    return ~((~x) >> n);
}

static int16_t add(int16_t a, int16_t b)
{
    return sat16((int32_t)a + (int32_t)b);
}

static int16_t sub(int16_t a, int16_t b)
{
    return sat16((int32_t)a - (int32_t)b);
}

static int16_t mult(int16_t a, int16_t b)
{
    return sat16(asr32((int32_t)a * (int32_t)b, 15));
}

static int16_t mult_r(int16_t a, int16_t b)
{
    return sat16(asr32((int32_t)a * (int32_t)b + 16384, 15));
}

static int16_t abs_s(int16_t a)
{
    if (a >= 0)
        return a;
    if (a == MIN16)
        return MAX16;
    return (int16_t)-a;
}

static int32_t L_mult(int16_t a, int16_t b)
{
    return sat32((int64_t)a * (int64_t)b * 2);
}

static int32_t L_add(int32_t a, int32_t b)
{
    return sat32((int64_t)a + (int64_t)b);
}

/* saturating left shift of a 32-bit value */
static int32_t L_shl(int32_t a, int n)
{
    return sat32((int64_t)a * ((int64_t)1 << n));
}

/* number of left shifts needed to normalise a (bit 30 differs from bit 31) */
static int norm32(int32_t a)
{
    uint32_t x;
    int n = 0;
    if (a == 0)
        return 0;
    x = a < 0 ? ~(uint32_t)a : (uint32_t)a;
    while (n < 31 && x < 0x40000000u) {
        x <<= 1;
        n++;
    }
    return n;
}

/* 15-bit fractional division num/denum, requires 0 <= num <= denum */
static int16_t gsm_div(int16_t num, int16_t denum)
{
    int32_t rem = num;
    int32_t den = denum;
    int32_t q = 0;
    int k;
    for (k = 0; k < 15; k++) {
        q <<= 1;
        rem <<= 1;
        if (rem >= den) {
            rem -= den;
            q++;
        }
    }
    return (int16_t)q;
}

/* ---- test signal ----------------------------------------------------- */

static const int32_t loudness[NFRAMES] = {
    1200, 8000, 32767, 0, 20000, 500, 6000, 30000
};

static uint32_t phase1, phase2, noise_state;

static int32_t triangle(uint32_t phase)
{
    int32_t x = (int32_t)(phase >> 16);
    return x < 32768 ? x - 16384 : 49151 - x;
}

static void generate_frame(int16_t *s, int f)
{
    uint32_t inc1 = 0x01000000u + (uint32_t)f * 0x00130000u;
    uint32_t inc2 = 0x04500000u - (uint32_t)f * 0x00210000u;
    int32_t amp = loudness[f];
    int n;
    for (n = 0; n < FRAME; n++) {
        int32_t v, noise;
        phase1 += inc1;
        phase2 += inc2;
        noise_state = noise_state * 1664525u + 1013904223u;
        noise = (int32_t)((noise_state >> 20) & 4095u) - 2048;
        v = (triangle(phase1) * 19 + triangle(phase2) * 9) / 32 + noise;
        s[n] = sat16(v * amp / 16384);
    }
}

/* ---- LPC analysis ---------------------------------------------------- */

/* returns the scaling applied (scalauto); the scaled copy is left in sc */
static int autocorrelation(const int16_t *s, int16_t *sc, int32_t *L_ACF)
{
    int16_t smax = 0;
    int scalauto;
    int k, i;

    for (k = 0; k < FRAME; k++) {
        int16_t t = abs_s(s[k]);
        if (t > smax)
            smax = t;
    }
    if (smax == 0)
        scalauto = 0;
    else
        scalauto = 4 - norm32((int32_t)smax * 65536);

    if (scalauto > 0) {
        int16_t factor = (int16_t)(16384 >> (scalauto - 1));
        for (k = 0; k < FRAME; k++)
            sc[k] = mult_r(s[k], factor);
    } else {
        for (k = 0; k < FRAME; k++)
            sc[k] = s[k];
    }

    for (k = 0; k <= ORDER; k++) {
        int32_t acc = 0;
        for (i = k; i < FRAME; i++)
            acc = L_add(acc, L_mult(sc[i], sc[i - k]));
        L_ACF[k] = acc;
    }
    return scalauto;
}

/* exact 64-bit recomputation of the autocorrelation, for checking */
static int check_autocorrelation(const int16_t *sc, const int32_t *L_ACF)
{
    int k, i;
    for (k = 0; k <= ORDER; k++) {
        int64_t acc = 0;
        for (i = k; i < FRAME; i++)
            acc += 2 * (int64_t)sc[i] * (int64_t)sc[i - k];
        if (acc != (int64_t)L_ACF[k])
            return 0;
    }
    return 1;
}

/* Schur recursion: r[1..8] from L_ACF[0..8] */
static void schur(const int32_t *L_ACF, int16_t *r)
{
    int16_t ACF[ORDER + 1], P[ORDER + 1], K[ORDER + 1];
    int shift, i, n, m;

    if (L_ACF[0] == 0) {
        for (i = 1; i <= ORDER; i++)
            r[i] = 0;
        return;
    }
    shift = norm32(L_ACF[0]);
    for (i = 0; i <= ORDER; i++)
        ACF[i] = sat16(asr32(L_shl(L_ACF[i], shift), 16));

    for (i = 1; i < ORDER; i++)
        K[ORDER + 1 - i] = ACF[i];
    for (i = 0; i <= ORDER; i++)
        P[i] = ACF[i];

    for (n = 1; n <= ORDER; n++) {
        int16_t mag = abs_s(P[1]);
        if (P[0] < mag) {
            for (i = n; i <= ORDER; i++)
                r[i] = 0;
            return;
        }
        r[n] = gsm_div(mag, P[0]);
        if (P[1] > 0)
            r[n] = (int16_t)-r[n];
        if (n == ORDER)
            return;
        P[0] = add(P[0], mult_r(P[1], r[n]));
        for (m = 1; m <= ORDER - n; m++) {
            P[m] = add(P[m + 1], mult_r(K[ORDER + 1 - m], r[n]));
            K[ORDER + 1 - m] = add(K[ORDER + 1 - m], mult_r(P[m + 1], r[n]));
        }
    }
}

static void reflection_to_lar(const int16_t *r, int16_t *LAR)
{
    int i;
    for (i = 1; i <= ORDER; i++) {
        int16_t t = abs_s(r[i]);
        if (t < 22118)
            t = (int16_t)(t >> 1);
        else if (t < 31130)
            t = (int16_t)(t - 11059);
        else
            t = (int16_t)((t - 26112) * 4);
        LAR[i] = r[i] < 0 ? (int16_t)-t : t;
    }
}

static const int16_t lar_A[ORDER + 1] = {
    0, 20480, 20480, 20480, 20480, 13964, 15360, 8534, 9036
};
static const int16_t lar_B[ORDER + 1] = {
    0, 0, 0, 2048, -2560, 94, -1792, -341, -1144
};
static const int16_t lar_MIC[ORDER + 1] = {
    0, -32, -32, -16, -16, -8, -8, -4, -4
};
static const int16_t lar_MAC[ORDER + 1] = {
    0, 31, 31, 15, 15, 7, 7, 3, 3
};
static const int16_t lar_INVA[ORDER + 1] = {
    0, 13107, 13107, 13107, 13107, 19223, 17476, 31454, 29708
};

static void quantize_lar(const int16_t *LAR, int16_t *LARc)
{
    int i;
    for (i = 1; i <= ORDER; i++) {
        int16_t t = mult(lar_A[i], LAR[i]);
        t = add(t, lar_B[i]);
        t = add(t, 256);
        t = (int16_t)asr32(t, 9);
        if (t > lar_MAC[i])
            t = lar_MAC[i];
        if (t < lar_MIC[i])
            t = lar_MIC[i];
        LARc[i] = (int16_t)(t - lar_MIC[i]);
    }
}

static void decode_lar(const int16_t *LARc, int16_t *LARpp)
{
    int i;
    for (i = 1; i <= ORDER; i++) {
        int16_t t1 = (int16_t)(add(LARc[i], lar_MIC[i]) * 1024);
        int16_t t2 = (int16_t)(lar_B[i] * 2);
        t1 = sub(t1, t2);
        t1 = mult_r(lar_INVA[i], t1);
        LARpp[i] = add(t1, t1);
    }
}

/* interpolated LARs for sub-segment seg (0..3) of the frame */
static void interpolate_lar(const int16_t *prev, const int16_t *cur,
                            int seg, int16_t *LARp)
{
    int i;
    for (i = 1; i <= ORDER; i++) {
        int16_t p = prev[i], c = cur[i];
        switch (seg) {
        case 0:
            LARp[i] = add(add((int16_t)asr32(p, 2), (int16_t)asr32(c, 2)),
                          (int16_t)asr32(p, 1));
            break;
        case 1:
            LARp[i] = add((int16_t)asr32(p, 1), (int16_t)asr32(c, 1));
            break;
        case 2:
            LARp[i] = add(add((int16_t)asr32(p, 2), (int16_t)asr32(c, 2)),
                          (int16_t)asr32(c, 1));
            break;
        default:
            LARp[i] = c;
            break;
        }
    }
}

static void lar_to_reflection(const int16_t *LARp, int16_t *rp)
{
    int i;
    for (i = 1; i <= ORDER; i++) {
        int16_t t = abs_s(LARp[i]);
        if (t < 11059)
            t = (int16_t)(t * 2);
        else if (t < 20070)
            t = (int16_t)(t + 11059);
        else
            t = add((int16_t)(t >> 2), 26112);
        rp[i] = LARp[i] < 0 ? (int16_t)-t : t;
    }
}

/* lattice analysis filter over count samples; u[0..7] is the state */
static void analysis_filter(const int16_t *rp, int count, const int16_t *s,
                            int16_t *d, int16_t *u)
{
    int k, i;
    for (k = 0; k < count; k++) {
        int16_t di = s[k];
        int16_t sav = di;
        for (i = 1; i <= ORDER; i++) {
            int16_t ui = u[i - 1];
            int16_t rpi = rp[i];
            u[i - 1] = sav;
            sav = add(ui, mult_r(rpi, di));
            di = add(di, mult_r(rpi, ui));
        }
        d[k] = di;
    }
}

/* lattice synthesis filter (inverse of the above); v[0..7] is the state */
static void synthesis_filter(const int16_t *rp, int count, const int16_t *d,
                             int16_t *sr, int16_t *v)
{
    int k, i;
    for (k = 0; k < count; k++) {
        int16_t sri = d[k];
        for (i = ORDER; i >= 1; i--) {
            sri = sub(sri, mult_r(rp[i], v[i - 1]));
            v[i] = add(v[i - 1], mult_r(rp[i], sri));
        }
        v[0] = sri;
        sr[k] = sri;
    }
}

/* ---- driver ------------------------------------------------------------ */

static const int seg_start[5] = { 0, 13, 27, 40, FRAME };

static int16_t lar_prev[ORDER + 1];
static int16_t filter_state[ORDER];

struct frame_result {
    int16_t LARc[ORDER + 1];
    int16_t d[FRAME];
    int acf_ok;
    int lar_ok;
    int recon_checked;
    int recon_ok;
    int scalauto;
};

static void process_frame(const int16_t *s, struct frame_result *res)
{
    int16_t sc[FRAME], sr[FRAME];
    int16_t r[ORDER + 1], LAR[ORDER + 1], LARpp[ORDER + 1];
    int16_t LARp[ORDER + 1], rp[4][ORDER + 1];
    int16_t v[ORDER + 1];
    int32_t L_ACF[ORDER + 1];
    uint32_t sat_before;
    int i, seg;

    res->scalauto = autocorrelation(s, sc, L_ACF);
    res->acf_ok = check_autocorrelation(sc, L_ACF);
    schur(L_ACF, r);
    reflection_to_lar(r, LAR);
    quantize_lar(LAR, res->LARc);

    res->lar_ok = 1;
    for (i = 1; i <= ORDER; i++)
        if (res->LARc[i] < 0 || res->LARc[i] > lar_MAC[i] - lar_MIC[i])
            res->lar_ok = 0;

    decode_lar(res->LARc, LARpp);
    for (seg = 0; seg < 4; seg++) {
        interpolate_lar(lar_prev, LARpp, seg, LARp);
        lar_to_reflection(LARp, rp[seg]);
    }

    for (i = 0; i < ORDER; i++)
        v[i] = filter_state[i];
    v[ORDER] = 0;

    sat_before = saturations;
    for (seg = 0; seg < 4; seg++)
        analysis_filter(rp[seg], seg_start[seg + 1] - seg_start[seg],
                        s + seg_start[seg], res->d + seg_start[seg],
                        filter_state);
    res->recon_checked = saturations == sat_before;

    for (seg = 0; seg < 4; seg++)
        synthesis_filter(rp[seg], seg_start[seg + 1] - seg_start[seg],
                         res->d + seg_start[seg], sr + seg_start[seg], v);
    res->recon_ok = memcmp(sr, s, sizeof sr) == 0;

    for (i = 1; i <= ORDER; i++)
        lar_prev[i] = LARpp[i];
}

static uint32_t mix(uint32_t h, uint32_t x)
{
    h = (h ^ x) * 0x01000193u;
    return h ^ (h >> 13);
}

int main(void)
{
    int16_t s[FRAME];
    struct frame_result res;
    uint32_t sum = 0x811c9dc5u;
    int failures = 0, checked = 0;
    int f, i;

    phase1 = 0x12345678u;
    phase2 = 0x9abcdef0u;
    noise_state = 20240601u;

    for (f = 0; f < NFRAMES; f++) {
        generate_frame(s, f);
        process_frame(s, &res);
        if (!res.acf_ok) {
            fprintf(stderr, "frame %d: autocorrelation mismatch\n", f);
            failures++;
        }
        if (!res.lar_ok) {
            fprintf(stderr, "frame %d: coded LAR out of range\n", f);
            failures++;
        }
        if (res.recon_checked) {
            checked++;
            if (!res.recon_ok) {
                fprintf(stderr, "frame %d: synthesis does not invert analysis\n", f);
                failures++;
            }
        }
        sum = mix(sum, (uint32_t)res.scalauto);
        for (i = 1; i <= ORDER; i++)
            sum = mix(sum, (uint32_t)res.LARc[i]);
        for (i = 0; i < FRAME; i++)
            sum = mix(sum, (uint32_t)(uint16_t)res.d[i]);
    }
    if (checked < NFRAMES / 2) {
        fprintf(stderr, "only %d frames could be checked for reconstruction\n",
                checked);
        failures++;
    }

    printf("checksum %08x\n", sum);
    if (sum != EXPECTED_CHECKSUM) {
        fprintf(stderr, "checksum mismatch: expected %08x\n", EXPECTED_CHECKSUM);
        failures++;
    }
    return failures == 0 ? 0 : 1;
}
