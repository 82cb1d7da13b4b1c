/*
 * qsort.c - quicksort of integer keys and of records with a callback.
 *
 * What it computes:
 *   1. A few thousand 32-bit keys from a fixed 32-bit LCG are sorted by a
 *      recursive quicksort: median-of-three pivot selection (which also
 *      places sentinels at both ends of the partition), Hoare-style
 *      partitioning that stops on keys equal to the pivot, recursion on
 *      the smaller part and iteration on the larger one, and insertion
 *      sort for parts below a small cutoff.  A second key array with many
 *      duplicate keys is sorted the same way.
 *   2. An array of records (key, id, payload) with many equal keys is
 *      sorted by a generic quicksort that receives its comparison
 *      function as a function pointer (in the manner of the C library's
 *      qsort, which is not used); the comparator orders by key and breaks
 *      ties by id.  The records are then re-sorted by a second comparator
 *      (payload, descending) through the same interface.
 *   Each result is verified: it must be in order, and it must be a
 *   permutation of the input (same element count per bucket of the top 8
 *   key bits, same sum and same xor for the keys; for the records, every
 *   id appears exactly once with its original key and payload).  A 32-bit
 *   checksum is taken over the sorted arrays.
 *
 * Reference: C. A. R. Hoare, "Quicksort", The Computer Journal 5(1),
 *   1962; R. Sedgewick, "Implementing Quicksort Programs", CACM 21(10),
 *   1978 (median-of-three, small-subfile cutoff).
 *
 * Published test vectors checked: none (sorting has none); correctness is
 * checked by the order and permutation tests above and by the checksum.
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

#define EXPECTED_CHECKSUM 0x6dfd3c88u

#define N_KEYS 3000
#define N_DUPS 1000
#define N_RECS 1200
#define CUTOFF 12

/* ------------------------------------------------------------------ */
/* Input generation                                                    */
/* ------------------------------------------------------------------ */

static uint32_t lcg_state;

static uint32_t lcg_next(void)
{
    lcg_state = lcg_state * 1103515245u + 12345u;
    return lcg_state;
}

static uint32_t mix32(uint32_t x)
{
    x ^= x >> 16;
    x *= 0x7feb352du;
    x ^= x >> 15;
    x *= 0x846ca68bu;
    x ^= x >> 16;
    return x;
}

static void gen_keys(uint32_t *a, int n, uint32_t seed, uint32_t modulus)
{
    int i;
    lcg_state = seed;
    for (i = 0; i < n; i++) {
        uint32_t v = mix32(lcg_next());
        a[i] = modulus ? v % modulus : v;
    }
}

/* ------------------------------------------------------------------ */
/* Quicksort of uint32_t keys                                          */
/* ------------------------------------------------------------------ */

static void swap_u32(uint32_t *a, int i, int j)
{
    uint32_t t = a[i];
    a[i] = a[j];
    a[j] = t;
}

static void insertion_sort_u32(uint32_t *a, int lo, int hi)
{
    int i, j;
    for (i = lo + 1; i <= hi; i++) {
        uint32_t v = a[i];
        j = i;
        while (j > lo && a[j - 1] > v) {
            a[j] = a[j - 1];
            j--;
        }
        a[j] = v;
    }
}

/* Orders a[lo], a[mid], a[hi]; returns the median value, which is then
 * stored at a[hi - 1]. */
static uint32_t median_of_three_u32(uint32_t *a, int lo, int hi)
{
    int mid = lo + (hi - lo) / 2;
    if (a[mid] < a[lo])
        swap_u32(a, mid, lo);
    if (a[hi] < a[lo])
        swap_u32(a, hi, lo);
    if (a[hi] < a[mid])
        swap_u32(a, hi, mid);
    swap_u32(a, mid, hi - 1);
    return a[hi - 1];
}

/* Partitions a[lo..hi] (hi - lo >= 2); returns the pivot's final index. */
static int partition_u32(uint32_t *a, int lo, int hi)
{
    uint32_t pivot = median_of_three_u32(a, lo, hi);
    int i = lo, j = hi - 1;
    for (;;) {
        while (a[++i] < pivot)
            ;
        while (a[--j] > pivot)
            ;
        if (i >= j)
            break;
        swap_u32(a, i, j);
    }
    swap_u32(a, i, hi - 1);
    return i;
}

static void quicksort_u32(uint32_t *a, int lo, int hi)
{
    while (hi - lo + 1 > CUTOFF) {
        int p = partition_u32(a, lo, hi);
        if (p - lo < hi - p) {
            quicksort_u32(a, lo, p - 1);
            lo = p + 1;
        } else {
            quicksort_u32(a, p + 1, hi);
            hi = p - 1;
        }
    }
    insertion_sort_u32(a, lo, hi);
}

/* ------------------------------------------------------------------ */
/* Generic quicksort of records with a comparison callback             */
/* ------------------------------------------------------------------ */

struct record {
    uint32_t key;
    uint32_t id;
    uint32_t payload;
};

typedef int (*record_cmp)(const struct record *, const struct record *);

static int cmp_key_then_id(const struct record *x, const struct record *y)
{
    if (x->key != y->key)
        return x->key < y->key ? -1 : 1;
    if (x->id != y->id)
        return x->id < y->id ? -1 : 1;
    return 0;
}

static int cmp_payload_desc(const struct record *x, const struct record *y)
{
    if (x->payload != y->payload)
        return x->payload > y->payload ? -1 : 1;
    if (x->id != y->id)
        return x->id < y->id ? -1 : 1;
    return 0;
}

static void swap_rec(struct record *r, int i, int j)
{
    struct record t = r[i];
    r[i] = r[j];
    r[j] = t;
}

static void insertion_sort_rec(struct record *r, int lo, int hi, record_cmp cmp)
{
    int i, j;
    for (i = lo + 1; i <= hi; i++) {
        struct record v = r[i];
        j = i;
        while (j > lo && cmp(&r[j - 1], &v) > 0) {
            r[j] = r[j - 1];
            j--;
        }
        r[j] = v;
    }
}

static int partition_rec(struct record *r, int lo, int hi, record_cmp cmp)
{
    int mid = lo + (hi - lo) / 2;
    int i, j;
    struct record pivot;

    if (cmp(&r[mid], &r[lo]) < 0)
        swap_rec(r, mid, lo);
    if (cmp(&r[hi], &r[lo]) < 0)
        swap_rec(r, hi, lo);
    if (cmp(&r[hi], &r[mid]) < 0)
        swap_rec(r, hi, mid);
    swap_rec(r, mid, hi - 1);
    pivot = r[hi - 1];

    i = lo;
    j = hi - 1;
    for (;;) {
        while (cmp(&r[++i], &pivot) < 0)
            ;
        while (cmp(&r[--j], &pivot) > 0)
            ;
        if (i >= j)
            break;
        swap_rec(r, i, j);
    }
    swap_rec(r, i, hi - 1);
    return i;
}

static void quicksort_rec(struct record *r, int lo, int hi, record_cmp cmp)
{
    while (hi - lo + 1 > CUTOFF) {
        int p = partition_rec(r, lo, hi, cmp);
        if (p - lo < hi - p) {
            quicksort_rec(r, lo, p - 1, cmp);
            lo = p + 1;
        } else {
            quicksort_rec(r, p + 1, hi, cmp);
            hi = p - 1;
        }
    }
    insertion_sort_rec(r, lo, hi, cmp);
}

static void sort_records(struct record *r, int n, record_cmp cmp)
{
    if (n > 1)
        quicksort_rec(r, 0, n - 1, cmp);
}

/* ------------------------------------------------------------------ */
/* Verification                                                        */
/* ------------------------------------------------------------------ */

struct key_summary {
    uint32_t sum;
    uint32_t xor_all;
    int count[256];
};

static void summarise(const uint32_t *a, int n, struct key_summary *s)
{
    int i;
    s->sum = 0;
    s->xor_all = 0;
    for (i = 0; i < 256; i++)
        s->count[i] = 0;
    for (i = 0; i < n; i++) {
        s->sum += a[i];
        s->xor_all ^= a[i];
        s->count[a[i] >> 24]++;
    }
}

static int same_summary(const struct key_summary *x, const struct key_summary *y)
{
    int i;
    if (x->sum != y->sum || x->xor_all != y->xor_all)
        return 0;
    for (i = 0; i < 256; i++)
        if (x->count[i] != y->count[i])
            return 0;
    return 1;
}

static int is_sorted_u32(const uint32_t *a, int n)
{
    int i;
    for (i = 1; i < n; i++)
        if (a[i - 1] > a[i])
            return 0;
    return 1;
}

static uint32_t checksum_u32(uint32_t sum, const uint32_t *a, int n)
{
    int i;
    for (i = 0; i < n; i++)
        sum = (sum ^ a[i]) * 0x01000193u + (uint32_t)i;
    return sum;
}

/* Sorts one key array and verifies it; returns 1 if all checks pass. */
static int sort_and_check_keys(uint32_t *a, int n, uint32_t *sum, const char *name)
{
    struct key_summary before, after;
    int ok = 1;

    summarise(a, n, &before);
    quicksort_u32(a, 0, n - 1);
    summarise(a, n, &after);
    if (!is_sorted_u32(a, n)) {
        fprintf(stderr, "FAIL: %s not sorted\n", name);
        ok = 0;
    }
    if (!same_summary(&before, &after)) {
        fprintf(stderr, "FAIL: %s is not a permutation of its input\n", name);
        ok = 0;
    }
    *sum = checksum_u32(*sum, a, n);
    return ok;
}

static void gen_records(struct record *r, uint32_t *orig_key, uint32_t *orig_payload, int n)
{
    int i;
    lcg_state = 0xc0ffee11u;
    for (i = 0; i < n; i++) {
        r[i].key = (lcg_next() >> 8) % 97u;
        r[i].id = (uint32_t)i;
        r[i].payload = mix32((uint32_t)i * 2654435761u) >> 12;
        orig_key[i] = r[i].key;
        orig_payload[i] = r[i].payload;
    }
}

static int check_records(const struct record *r, int n, record_cmp cmp,
                         const uint32_t *orig_key, const uint32_t *orig_payload,
                         unsigned char *seen, const char *name)
{
    int i, ok = 1;

    for (i = 1; i < n; i++)
        if (cmp(&r[i - 1], &r[i]) >= 0) {
            fprintf(stderr, "FAIL: %s: records %d and %d out of order\n", name, i - 1, i);
            ok = 0;
            break;
        }
    memset(seen, 0, (size_t)n);
    for (i = 0; i < n; i++) {
        uint32_t id = r[i].id;
        if (id >= (uint32_t)n || seen[id] || r[i].key != orig_key[id] ||
            r[i].payload != orig_payload[id]) {
            fprintf(stderr, "FAIL: %s: record %d is not from the input\n", name, i);
            ok = 0;
            break;
        }
        seen[id] = 1;
    }
    return ok;
}

static uint32_t checksum_records(uint32_t sum, const struct record *r, int n)
{
    int i;
    for (i = 0; i < n; i++) {
        sum = (sum ^ r[i].key) * 0x01000193u;
        sum = (sum ^ r[i].id) * 0x01000193u;
        sum += r[i].payload;
    }
    return sum;
}

int main(void)
{
    static uint32_t keys[N_KEYS];
    static uint32_t dups[N_DUPS];
    static struct record recs[N_RECS];
    static uint32_t orig_key[N_RECS], orig_payload[N_RECS];
    static unsigned char seen[N_RECS];
    uint32_t sum = 0x811c9dc5u;
    int ok = 1;

    gen_keys(keys, N_KEYS, 0x2545f491u, 0);
    if (!sort_and_check_keys(keys, N_KEYS, &sum, "keys"))
        ok = 0;

    gen_keys(dups, N_DUPS, 0x9e3779b9u, 37u);
    if (!sort_and_check_keys(dups, N_DUPS, &sum, "duplicate keys"))
        ok = 0;

    gen_records(recs, orig_key, orig_payload, N_RECS);
    sort_records(recs, N_RECS, cmp_key_then_id);
    if (!check_records(recs, N_RECS, cmp_key_then_id, orig_key, orig_payload, seen,
                       "records by key"))
        ok = 0;
    sum = checksum_records(sum, recs, N_RECS);

    sort_records(recs, N_RECS, cmp_payload_desc);
    if (!check_records(recs, N_RECS, cmp_payload_desc, orig_key, orig_payload, seen,
                       "records by payload"))
        ok = 0;
    sum = checksum_records(sum, recs, N_RECS);

    printf("checksum %08x\n", sum);
    if (sum != EXPECTED_CHECKSUM) {
        fprintf(stderr, "FAIL: checksum %08x, expected %08x\n", sum, EXPECTED_CHECKSUM);
        ok = 0;
    }
    return ok ? 0 : 1;
}
