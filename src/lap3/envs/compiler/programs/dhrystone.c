/*
 * dhrystone.c - a Dhrystone-style synthetic integer benchmark.
 *
 * The program mimics the statement mix of Weicker's synthetic "Dhrystone"
 * benchmark with its own code: records that are linked by pointers and
 * copied field by field, string copy and comparison of fixed 30-character
 * strings, an enumeration type driven through switch statements, procedure
 * calls with by-reference (pointer) parameters, small integer arithmetic
 * (multiplication, division, modulo), and updates of a 50-element and a
 * 50x50-element global array.  The main loop is executed a fixed number of
 * times (RUNS).
 *
 * Almost every value computed in the loop is the same in every iteration,
 * so after the loop the globals, the records and the loop's final local
 * values must have values that can be derived by hand (see the comments in
 * check_results); the only run-dependent values are a few array elements
 * and a counter that grow linearly with RUNS.  The program compares all of
 * them with the values derived by reasoning, then folds them into a 32-bit
 * checksum and compares that with its expected value.
 *
 * Reference: R. P. Weicker, "Dhrystone: A Synthetic Systems Programming
 * Benchmark", Communications of the ACM 27(10), 1984 (the style of the
 * workload only; none of its code is used).
 *
 * Written for lap3; named after the CHStone program of the same name.
 */
#include <stdio.h>
#include <stdint.h>
#include <string.h>

#define RUNS 1000
#define TEXT_LEN 30
#define DIM 50
#define EXPECTED_CHECKSUM 0xfb6d9d1bu

typedef enum {
    SHADE_RED,
    SHADE_AMBER,
    SHADE_GREEN,
    SHADE_BLUE,
    SHADE_VIOLET
} shade_t;

struct record {
    struct record *link;
    shade_t variant;
    shade_t shade;
    int amount;
    char text[TEXT_LEN + 1];
};

struct loop_state {
    int a, b, c;
    shade_t sh;
    char str1[TEXT_LEN + 1];
    char str2[TEXT_LEN + 1];
};

static struct record rec_pool[2];
static struct record *g_rec;
static int g_int;
static int g_flag;
static char g_ch1, g_ch2;
static int g_matches;
static uint32_t g_total;
static int g_list[DIM];
static int g_table[DIM][DIM];

static const char text_first[] = "LAP3 SYNTHETIC TEXT, 1ST COPY.";
static const char text_second[] = "LAP3 SYNTHETIC TEXT, 2ND COPY.";
static const char text_record[] = "LAP3 SYNTHETIC TEXT, RECORD 1.";

/* ---- strings ----------------------------------------------------------- */

static void text_copy(char *dst, const char *src)
{
    int i;
    for (i = 0; src[i] != '\0'; i++)
        dst[i] = src[i];
    dst[i] = '\0';
}

static int text_compare(const char *a, const char *b)
{
    int i = 0;
    while (a[i] != '\0' && a[i] == b[i])
        i++;
    return (int)(unsigned char)a[i] - (int)(unsigned char)b[i];
}

/* equal characters: remember the character and answer AMBER, else RED */
static shade_t char_class(char c1, char c2)
{
    if (c1 != c2)
        return SHADE_RED;
    g_ch1 = c1;
    return SHADE_AMBER;
}

/* nonzero if s1 sorts after s2; the number of positions at which the two
   strings agree is returned through *matches */
static int text_after(const char *s1, const char *s2, int *matches)
{
    int i, m = 0;
    for (i = 0; i < TEXT_LEN; i++)
        if (char_class(s1[i], s2[i]) == SHADE_AMBER)
            m++;
    *matches = m;
    return text_compare(s1, s2) > 0;
}

/* ---- enumerations -------------------------------------------------------- */

static int shade_ok(shade_t s)
{
    return s == SHADE_GREEN || s == SHADE_BLUE;
}

static void pick_shade(shade_t in, shade_t *out)
{
    *out = in;
    if (!shade_ok(in))
        *out = SHADE_VIOLET;
    switch (in) {
    case SHADE_RED:
        *out = SHADE_RED;
        break;
    case SHADE_AMBER:
        *out = g_int > 100 ? SHADE_RED : SHADE_BLUE;
        break;
    case SHADE_GREEN:
        *out = SHADE_AMBER;
        break;
    case SHADE_BLUE:
        break;
    case SHADE_VIOLET:
        *out = SHADE_GREEN;
        break;
    }
}

/* ---- integers and arrays ------------------------------------------------- */

static void sum3(int x, int y, int *out)
{
    *out = x + y + 2;
}

/* brings *p down in steps that depend on g_ch1, then subtracts g_int */
static void settle(int *p)
{
    int t = *p + 7;
    while (t > *p + 2) {
        if (g_ch1 == 'B')
            t -= 2;
        else
            t -= 1;
    }
    *p = t - g_int;
}

static void fill_arrays(int list[DIM], int table[DIM][DIM], int x, int y)
{
    int base = x + 5;
    int j;
    list[base] = y;
    list[base + 1] = list[base] * 2;
    list[base + 30] = base;
    for (j = base; j <= base + 2; j++)
        table[base][j] = base + j;
    table[base][base - 1] += 1;
    table[base + 20][base] = list[base + 1];
    for (j = 0; j < 10; j++)
        list[40 + j] += j;
    g_int = 5;
}

/* ---- records --------------------------------------------------------------- */

static void copy_record(struct record *dst, const struct record *src)
{
    dst->link = src->link;
    dst->variant = src->variant;
    dst->shade = src->shade;
    dst->amount = src->amount;
    text_copy(dst->text, src->text);
}

/* advance a pointer passed by reference one step along its chain */
static void follow(struct record **pp)
{
    if (*pp != NULL)
        *pp = (*pp)->link;
}

static void update_record(struct record *r)
{
    struct record *succ = r->link;
    copy_record(succ, g_rec);
    r->amount = 5;
    succ->amount = r->amount + 1;
    succ->link = r;
    follow(&succ->link);
    if (succ->variant == SHADE_RED) {
        pick_shade(r->shade, &succ->shade);
        sum3(succ->amount, 10, &succ->amount);
        succ->variant = SHADE_GREEN;
    } else {
        copy_record(r, succ);
    }
}

/* ---- the benchmark ------------------------------------------------------- */

static void proc_start(void)
{
    g_ch1 = 'A';
    g_flag = 0;
}

static void proc_letters(void)
{
    int hit = g_ch1 == 'A';
    g_flag = hit || g_flag;
    g_ch2 = 'B';
}

static int table_init(int i, int j)
{
    return (i * 3 + j * 7) % 13;
}

static void init_globals(void)
{
    int i, j;
    for (i = 0; i < DIM; i++) {
        g_list[i] = i;
        for (j = 0; j < DIM; j++)
            g_table[i][j] = table_init(i, j);
    }
    rec_pool[0].link = &rec_pool[1];
    rec_pool[0].variant = SHADE_RED;
    rec_pool[0].shade = SHADE_GREEN;
    rec_pool[0].amount = 40;
    text_copy(rec_pool[0].text, text_record);
    rec_pool[1].link = NULL;
    rec_pool[1].variant = SHADE_VIOLET;
    rec_pool[1].shade = SHADE_VIOLET;
    rec_pool[1].amount = 0;
    text_copy(rec_pool[1].text, "");
    g_rec = &rec_pool[0];
    g_int = 0;
    g_flag = 0;
    g_ch1 = ' ';
    g_ch2 = ' ';
    g_matches = 0;
    g_total = 0;
}

static void benchmark(struct loop_state *st)
{
    int run, a = 0, b = 0, c = 0;
    shade_t sh = SHADE_RED;
    char ch;

    text_copy(st->str1, text_first);
    for (run = 1; run <= RUNS; run++) {
        proc_start();
        proc_letters();
        a = 2;
        b = 3;
        text_copy(st->str2, text_second);
        sh = SHADE_AMBER;
        g_flag = !text_after(st->str1, st->str2, &g_matches);
        while (a < b) {
            c = 4 * a - b;
            sum3(a, b, &c);
            a++;
        }
        fill_arrays(g_list, g_table, a, c);
        update_record(g_rec);
        for (ch = 'A'; ch <= g_ch2; ch++) {
            if (char_class(ch, 'B') == SHADE_AMBER) {
                pick_shade(sh, &sh);
                a = a + (ch - 'A');
            }
        }
        b = b * a;
        a = b / c;
        b = 7 * (b - a) - c;
        settle(&a);
        g_total += (uint32_t)(b - a) + (uint32_t)(run % 3);
    }
    st->a = a;
    st->b = b;
    st->c = c;
    st->sh = sh;
}

/* ---- checking ------------------------------------------------------------ */

static int failures;

static void expect_int(const char *what, long got, long want)
{
    if (got != want) {
        fprintf(stderr, "%s: got %ld, expected %ld\n", what, got, want);
        failures++;
    }
}

static void expect_text(const char *what, const char *got, const char *want)
{
    if (strcmp(got, want) != 0) {
        fprintf(stderr, "%s: got \"%s\", expected \"%s\"\n", what, got, want);
        failures++;
    }
}

static int expected_list(int i)
{
    /* fill_arrays(list, table, 3, 7) every run: base = 8 */
    if (i == 8)
        return 7;                 /* list[base] = c = 7 */
    if (i == 9)
        return 14;                /* list[base + 1] = 2 * 7 */
    if (i == 38)
        return 8;                 /* list[base + 30] = base */
    if (i >= 40)
        return i + RUNS * (i - 40); /* += (i - 40) in each run */
    return i;
}

static int expected_table(int i, int j)
{
    if (i == 8 && j >= 8 && j <= 10)
        return 8 + j;             /* table[base][j] = base + j */
    if (i == 8 && j == 7)
        return table_init(8, 7) + RUNS; /* incremented once per run */
    if (i == 28 && j == 8)
        return 14;                /* table[base + 20][base] = list[9] */
    return table_init(i, j);
}

static void check_results(const struct loop_state *st)
{
    char name[64];
    int i, j;
    long rest;

    /*
     * One run: proc_start/proc_letters give g_ch1 = 'A', g_flag = 1,
     * g_ch2 = 'B'.  The strings differ only at positions 21..23 ("1ST" vs
     * "2ND"), so 27 positions match, the last matching one holding '.', and
     * str1 sorts before str2: g_flag = !0 = 1.  The while loop runs once:
     * c = 4*2-3 = 5, then c = 2+3+2 = 7, a = 3.  fill_arrays(3, 7) sets
     * g_int = 5.  In the character loop only 'B' matches 'B' (g_ch1 = 'B'),
     * pick_shade(AMBER) gives BLUE since g_int <= 100, and a = 3 + 1 = 4.
     * Then b = 3*4 = 12, a = 12/7 = 1, b = 7*(12-1)-7 = 70; settle(&a)
     * steps t = 8, 6, 4, 2 (g_ch1 == 'B') and gives a = 2 - 5 = -3.
     */
    expect_int("a", st->a, -3);
    expect_int("b", st->b, 70);
    expect_int("c", st->c, 7);
    expect_int("sh", (long)st->sh, (long)SHADE_BLUE);
    expect_text("str1", st->str1, text_first);
    expect_text("str2", st->str2, text_second);

    expect_int("g_int", g_int, 5);
    expect_int("g_flag", g_flag, 1);
    expect_int("g_ch1", g_ch1, 'B');
    expect_int("g_ch2", g_ch2, 'B');
    expect_int("g_matches", g_matches, 27);
    /* b - a = 73 in every run, plus run % 3 summed over runs 1..RUNS:
       each full cycle (1, 2, 0) adds 3, a partial cycle adds 1 or 1 + 2 */
    rest = RUNS % 3 == 0 ? 0 : RUNS % 3 == 1 ? 1 : 3;
    expect_int("g_total", (long)g_total, 73L * RUNS + (RUNS / 3) * 3 + rest);

    /*
     * update_record(&rec_pool[0]): the successor rec_pool[1] receives a copy
     * of rec_pool[0] (variant RED, shade GREEN, the record text), then
     * rec_pool[0].amount = 5, succ->amount = 6, succ->link = rec_pool[0],
     * follow() moves it on to rec_pool[0].link = rec_pool[1] (a self link);
     * as the variant is RED, succ->shade = pick_shade(GREEN) = AMBER,
     * succ->amount = 6+10+2 = 18 and succ->variant = GREEN.
     */
    expect_int("g_rec", g_rec == &rec_pool[0], 1);
    expect_int("rec0.link", rec_pool[0].link == &rec_pool[1], 1);
    expect_int("rec0.variant", (long)rec_pool[0].variant, (long)SHADE_RED);
    expect_int("rec0.shade", (long)rec_pool[0].shade, (long)SHADE_GREEN);
    expect_int("rec0.amount", rec_pool[0].amount, 5);
    expect_text("rec0.text", rec_pool[0].text, text_record);
    expect_int("rec1.link", rec_pool[1].link == &rec_pool[1], 1);
    expect_int("rec1.variant", (long)rec_pool[1].variant, (long)SHADE_GREEN);
    expect_int("rec1.shade", (long)rec_pool[1].shade, (long)SHADE_AMBER);
    expect_int("rec1.amount", rec_pool[1].amount, 18);
    expect_text("rec1.text", rec_pool[1].text, text_record);

    for (i = 0; i < DIM; i++) {
        if (g_list[i] != expected_list(i)) {
            sprintf(name, "g_list[%d]", i);
            expect_int(name, g_list[i], expected_list(i));
        }
        for (j = 0; j < DIM; j++) {
            if (g_table[i][j] != expected_table(i, j)) {
                sprintf(name, "g_table[%d][%d]", i, j);
                expect_int(name, g_table[i][j], expected_table(i, j));
            }
        }
    }
}

static uint32_t mix(uint32_t h, uint32_t x)
{
    h = (h ^ x) * 0x01000193u;
    return h ^ (h >> 11);
}

static uint32_t mix_text(uint32_t h, const char *s)
{
    int i;
    for (i = 0; s[i] != '\0'; i++)
        h = mix(h, (uint32_t)(unsigned char)s[i]);
    return h;
}

static uint32_t mix_record(uint32_t h, const struct record *r)
{
    h = mix(h, (uint32_t)(r->link - rec_pool));
    h = mix(h, (uint32_t)r->variant);
    h = mix(h, (uint32_t)r->shade);
    h = mix(h, (uint32_t)r->amount);
    return mix_text(h, r->text);
}

static uint32_t compute_checksum(const struct loop_state *st)
{
    uint32_t h = 0x811c9dc5u;
    int i, j;
    h = mix(h, (uint32_t)st->a);
    h = mix(h, (uint32_t)st->b);
    h = mix(h, (uint32_t)st->c);
    h = mix(h, (uint32_t)st->sh);
    h = mix_text(h, st->str1);
    h = mix_text(h, st->str2);
    h = mix(h, (uint32_t)g_int);
    h = mix(h, (uint32_t)g_flag);
    h = mix(h, (uint32_t)(unsigned char)g_ch1);
    h = mix(h, (uint32_t)(unsigned char)g_ch2);
    h = mix(h, (uint32_t)g_matches);
    h = mix(h, g_total);
    h = mix_record(h, &rec_pool[0]);
    h = mix_record(h, &rec_pool[1]);
    for (i = 0; i < DIM; i++) {
        h = mix(h, (uint32_t)g_list[i]);
        for (j = 0; j < DIM; j++)
            h = mix(h, (uint32_t)g_table[i][j]);
    }
    return h;
}

int main(void)
{
    struct loop_state st;
    uint32_t sum;

    memset(&st, 0, sizeof st);
    init_globals();
    benchmark(&st);
    check_results(&st);
    sum = compute_checksum(&st);

    printf("checksum %08x\n", sum);
    if (sum != EXPECTED_CHECKSUM) {
        fprintf(stderr, "checksum mismatch: expected %08x\n", EXPECTED_CHECKSUM);
        failures++;
    }
    return failures == 0 ? 0 : 1;
}
