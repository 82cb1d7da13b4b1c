/*
 * matmul.c - integer matrix multiplication benchmark.
 *
 * Multiplies several pairs of 32x32 matrices of uint32_t entries (wrapping
 * arithmetic modulo 2^32; the entries come from a small linear congruential
 * generator) in three ways: the textbook i-j-k triple loop, a variant that
 * first transposes the right-hand operand so that both operands are read
 * row-wise, and a cache-blocked (tiled) variant that accumulates into the
 * result tile by tile.  The program checks that
 *   - all three variants produce identical products,
 *   - the trace of each product equals sum_i sum_k A[i][k] * B[k][i],
 *     computed directly from the operands,
 *   - the row sums of each product equal A * (B * 1), and the column sums
 *     equal (1^T * A) * B, both computed with matrix-vector products only.
 * (These identities hold exactly in the ring of integers modulo 2^32.)
 * Finally it folds every product entry, trace and row sum into a 32-bit
 * checksum and compares it with the expected value.
 *
 * Reference: the classical definition of the matrix product C = A B,
 * C[i][j] = sum_k A[i][k] B[k][j]; loop tiling as described in standard
 * compiler textbooks.
 *
 * Written for lap3; named after the CHStone program of the same name.
 */
#include <stdio.h>
#include <stdint.h>
#include <string.h>

#define N 32
#define BLOCK 8
#define PAIRS 2
#define EXPECTED_CHECKSUM 0x3029ab89u

typedef uint32_t matrix[N][N];

static uint32_t lcg_state;

static uint32_t lcg_next(void)
{
    lcg_state = lcg_state * 1103515245u + 12345u;
    return (lcg_state >> 16) & 0x7fffu;
}

static void fill_matrix(matrix m, uint32_t seed)
{
    int i, j;
    lcg_state = seed;
    for (i = 0; i < N; i++)
        for (j = 0; j < N; j++)
            m[i][j] = (lcg_next() % 201u) + (uint32_t)(i * 3 + j) * 17u;
}

static void mul_naive(matrix a, matrix b, matrix c)
{
    int i, j, k;
    for (i = 0; i < N; i++) {
        for (j = 0; j < N; j++) {
            uint32_t s = 0;
            for (k = 0; k < N; k++)
                s += a[i][k] * b[k][j];
            c[i][j] = s;
        }
    }
}

static void transpose(matrix src, matrix dst)
{
    int i, j;
    for (i = 0; i < N; i++)
        for (j = 0; j < N; j++)
            dst[j][i] = src[i][j];
}

static uint32_t dot_rows(const uint32_t *x, const uint32_t *y)
{
    uint32_t s = 0;
    int k;
    for (k = 0; k < N; k++)
        s += x[k] * y[k];
    return s;
}

static void mul_transposed(matrix a, matrix b, matrix c)
{
    static matrix bt;
    int i, j;
    transpose(b, bt);
    for (i = 0; i < N; i++)
        for (j = 0; j < N; j++)
            c[i][j] = dot_rows(a[i], bt[j]);
}

static void mul_blocked(matrix a, matrix b, matrix c)
{
    int ii, jj, kk, i, j, k;
    memset(c, 0, sizeof(matrix));
    for (ii = 0; ii < N; ii += BLOCK)
        for (kk = 0; kk < N; kk += BLOCK)
            for (jj = 0; jj < N; jj += BLOCK)
                for (i = ii; i < ii + BLOCK; i++)
                    for (k = kk; k < kk + BLOCK; k++) {
                        uint32_t aik = a[i][k];
                        for (j = jj; j < jj + BLOCK; j++)
                            c[i][j] += aik * b[k][j];
                    }
}

static int matrices_equal(matrix x, matrix y)
{
    int i, j;
    for (i = 0; i < N; i++)
        for (j = 0; j < N; j++)
            if (x[i][j] != y[i][j])
                return 0;
    return 1;
}

static uint32_t trace(matrix m)
{
    uint32_t t = 0;
    int i;
    for (i = 0; i < N; i++)
        t += m[i][i];
    return t;
}

/* trace(A B) computed from the operands without forming the product */
static uint32_t trace_of_product(matrix a, matrix b)
{
    uint32_t t = 0;
    int i, k;
    for (i = 0; i < N; i++)
        for (k = 0; k < N; k++)
            t += a[i][k] * b[k][i];
    return t;
}

static void mat_vec(matrix m, const uint32_t *v, uint32_t *out)
{
    int i;
    for (i = 0; i < N; i++)
        out[i] = dot_rows(m[i], v);
}

static void vec_mat(const uint32_t *v, matrix m, uint32_t *out)
{
    int i, j;
    for (j = 0; j < N; j++)
        out[j] = 0;
    for (i = 0; i < N; i++)
        for (j = 0; j < N; j++)
            out[j] += v[i] * m[i][j];
}

static void row_sums(matrix m, uint32_t *out)
{
    int i, j;
    for (i = 0; i < N; i++) {
        uint32_t s = 0;
        for (j = 0; j < N; j++)
            s += m[i][j];
        out[i] = s;
    }
}

static void col_sums(matrix m, uint32_t *out)
{
    int i, j;
    for (j = 0; j < N; j++) {
        uint32_t s = 0;
        for (i = 0; i < N; i++)
            s += m[i][j];
        out[j] = s;
    }
}

static int vectors_equal(const uint32_t *x, const uint32_t *y)
{
    int i;
    for (i = 0; i < N; i++)
        if (x[i] != y[i])
            return 0;
    return 1;
}

static uint32_t mix(uint32_t h, uint32_t x)
{
    h ^= x;
    h *= 16777619u;
    h ^= h >> 15;
    return h;
}

static uint32_t checksum_matrix(uint32_t h, matrix m)
{
    int i, j;
    for (i = 0; i < N; i++)
        for (j = 0; j < N; j++)
            h = mix(h, m[i][j]);
    return h;
}

static matrix mat_a, mat_b, prod_naive, prod_trans, prod_block;

int main(void)
{
    uint32_t ones[N], tmp[N], expect[N], got[N];
    uint32_t sum = 2166136261u;
    int failures = 0;
    int p, i;

    for (i = 0; i < N; i++)
        ones[i] = 1u;

    for (p = 0; p < PAIRS; p++) {
        uint32_t tr;
        fill_matrix(mat_a, 1u + (uint32_t)p * 7919u);
        fill_matrix(mat_b, 4242u + (uint32_t)p * 104729u);

        mul_naive(mat_a, mat_b, prod_naive);
        mul_transposed(mat_a, mat_b, prod_trans);
        mul_blocked(mat_a, mat_b, prod_block);

        if (!matrices_equal(prod_naive, prod_trans)) {
            fprintf(stderr, "pair %d: transposed product differs\n", p);
            failures++;
        }
        if (!matrices_equal(prod_naive, prod_block)) {
            fprintf(stderr, "pair %d: blocked product differs\n", p);
            failures++;
        }

        tr = trace(prod_naive);
        if (tr != trace_of_product(mat_a, mat_b)) {
            fprintf(stderr, "pair %d: trace mismatch\n", p);
            failures++;
        }

        /* row sums: C 1 == A (B 1) */
        mat_vec(mat_b, ones, tmp);
        mat_vec(mat_a, tmp, expect);
        row_sums(prod_block, got);
        if (!vectors_equal(expect, got)) {
            fprintf(stderr, "pair %d: row sums mismatch\n", p);
            failures++;
        }
        sum = mix(sum, tr);
        for (i = 0; i < N; i++)
            sum = mix(sum, got[i]);

        /* column sums: 1^T C == (1^T A) B */
        vec_mat(ones, mat_a, tmp);
        vec_mat(tmp, mat_b, expect);
        col_sums(prod_trans, got);
        if (!vectors_equal(expect, got)) {
            fprintf(stderr, "pair %d: column sums mismatch\n", p);
            failures++;
        }

        sum = checksum_matrix(sum, prod_naive);
    }

    printf("checksum %08x\n", sum);
    if (sum != EXPECTED_CHECKSUM) {
        fprintf(stderr, "checksum mismatch: expected %08x\n", EXPECTED_CHECKSUM);
        failures++;
    }
    return failures == 0 ? 0 : 1;
}
