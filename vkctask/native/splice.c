/* splice: a block's JSON messages of one JsonTemplate (vkctask/log/template.py), in one pass.
 *
 * A template is its constant text cut at its slots: pieces p_0 .. p_S around S slots, each
 * slot either a float (the next number of the block's float text) or a raw value (one entry
 * per message of a raw column). Message i is
 *
 *     p_0 v_0 p_1 v_1 ... v_{S-1} p_S
 *
 * where a float slot's v is the next token of `text`, orjson's text of the block's floats in C
 * order ("[a,b,c,...]": orjson's shortest round-trip text of each double, "null" for NaN and
 * +-inf), and a raw slot's v is entry i of its raw column. The Python path builds the same
 * bytes with one bytes.split of `text` and one bytes.join per message; this writes every
 * message into one buffer, back to back, with no allocation, and records where each ends.
 * Where the buffer has room (the caller leaves 32 bytes beyond the messages) the pieces and
 * raw values go by 16-byte moves and each number by 8-byte moves as it is scanned, never
 * past out + out_cap nor past the end of text, consts or raws.
 *
 * Arguments:
 *   text, text_len    orjson's text of the floats (B * floats numbers), or empty without floats
 *   nb, nslots        messages B and slots S
 *   consts, const_off the pieces back to back; piece j is consts[const_off[j] .. const_off[j+1])
 *   slot              per slot: -1 a float, else the raw column it reads (0 .. columns - 1)
 *   raws, raw_off     the raw columns' entries back to back, column by column; entry i of
 *                     column c is raws[raw_off[c*B + i] .. raw_off[c*B + i + 1])
 *   out, out_cap      the output buffer and its size
 *   ends              per message, the offset in `out` where it ends
 * Returns the bytes written, or -1 if `text` does not hold exactly the numbers the slots take
 * or `out` is too small (nothing is read or written out of bounds either way).
 */
#include <stdint.h>
#include <string.h>

/* n bytes from src to dst: the pieces and numbers are a few to a few dozen bytes, where a
 * call of memcpy per copy costs more than the copy (8 bytes a move, then byte by byte). */
static inline void copy_short(char *dst, const char *src, int64_t n) {
    while (n >= 8) {
        memcpy(dst, src, 8);
        dst += 8;
        src += 8;
        n -= 8;
    }
    while (n-- > 0) {
        *dst++ = *src++;
    }
}

/* n bytes from src to dst by 16-byte moves, which may write up to 15 bytes past dst + n and
 * read up to 15 past src + n: for callers that checked there is room on both sides (most
 * pieces and raw values are a few bytes: one move, no loop on the length). */
static inline void copy_over(char *dst, const char *src, int64_t n) {
    do {
        memcpy(dst, src, 16);
        dst += 16;
        src += 16;
        n -= 16;
    } while (n > 0);
}

/* The number starting at text[pos], copied to dst as it is scanned (8 bytes a move, up to 7
 * past its end: the caller checked there is room), up to the first ',' or ']'; returns where
 * it ends in text (len if none; then nothing past text + len was read). */
static inline int64_t copy_number(char *dst, const char *text, int64_t pos, int64_t len) {
    int64_t start = pos;
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__ && defined(__GNUC__)
    const uint64_t ones = 0x0101010101010101ULL, highs = 0x8080808080808080ULL;
    const uint64_t comma = ones * (uint64_t)',', close = ones * (uint64_t)']';
    while (len - pos >= 8) {
        uint64_t x;
        memcpy(&x, text + pos, 8);
        memcpy(dst + (pos - start), &x, 8);
        uint64_t a = x ^ comma, b = x ^ close;
        uint64_t m = ((a - ones) & ~a & highs) | ((b - ones) & ~b & highs);
        if (m) {
            return pos + (int64_t)(__builtin_ctzll(m) >> 3);
        }
        pos += 8;
    }
#endif
    while (pos < len && text[pos] != ',' && text[pos] != ']') {
        dst[pos - start] = text[pos];
        pos++;
    }
    return pos;
}

/* Where the number starting at text[pos] ends: the first ',' or ']' at or after pos (len if
 * none). Eight bytes at a time on a little-endian machine (the lowest byte of the word that
 * is a ',' or a ']', by the classic has-zero-byte test of x ^ c: exact for the lowest such
 * byte), byte by byte for the last few. */
static inline int64_t number_end(const char *text, int64_t pos, int64_t len) {
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__ && defined(__GNUC__)
    const uint64_t ones = 0x0101010101010101ULL, highs = 0x8080808080808080ULL;
    const uint64_t comma = ones * (uint64_t)',', close = ones * (uint64_t)']';
    while (len - pos >= 8) {
        uint64_t x;
        memcpy(&x, text + pos, 8);
        uint64_t a = x ^ comma, b = x ^ close;
        uint64_t m = ((a - ones) & ~a & highs) | ((b - ones) & ~b & highs);
        if (m) {
            return pos + (int64_t)(__builtin_ctzll(m) >> 3);
        }
        pos += 8;
    }
#endif
    while (pos < len && text[pos] != ',' && text[pos] != ']') {
        pos++;
    }
    return pos;
}

int64_t vkc_splice(const char *text, int64_t text_len, int64_t nb, int64_t nslots,
                   const char *consts, const int64_t *const_off, const int32_t *slot,
                   const char *raws, const int64_t *raw_off, char *out, int64_t out_cap,
                   int64_t *ends) {
    int64_t pos = 0, w = 0, floats = 0;
    for (int64_t s = 0; s < nslots; s++) {
        if (slot[s] < 0) {
            floats++;
        }
    }
    if (floats > 0) {
        if (text_len < 2 || text[0] != '[' || text[text_len - 1] != ']') {
            return -1;
        }
        pos = 1;
    }
    /* the ends of the constant and raw text: a 16-byte move reads no further (copy_over) */
    const int64_t consts_end = const_off[nslots + 1];
    int64_t ncolumns = 0;
    for (int64_t s = 0; s < nslots; s++) {
        if (slot[s] >= ncolumns) {
            ncolumns = (int64_t)slot[s] + 1;
        }
    }
    const int64_t raws_end = raw_off[ncolumns * nb];
    for (int64_t i = 0; i < nb; i++) {
        for (int64_t s = 0;; s++) {
            int64_t a = const_off[s];
            int64_t n = const_off[s + 1] - a;
            if (n > out_cap - w) {
                return -1;
            }
            if (n + 16 <= out_cap - w && a + n + 16 <= consts_end) {
                copy_over(out + w, consts + a, n);
            } else {
                copy_short(out + w, consts + a, n);
            }
            w += n;
            if (s == nslots) {
                break;
            }
            int32_t k = slot[s];
            if (k < 0) {
                /* the number, copied as it is scanned (it is no longer than the text left) */
                if (text_len - pos > out_cap - w) {
                    return -1;
                }
                int64_t start = pos;
                if (text_len - pos + 8 <= out_cap - w) {
                    pos = copy_number(out + w, text, pos, text_len);
                    if (pos >= text_len || pos == start) {
                        return -1;
                    }
                } else {
                    pos = number_end(text, pos, text_len);
                    if (pos >= text_len || pos == start) {
                        return -1;
                    }
                    copy_short(out + w, text + start, pos - start);
                }
                w += pos - start;
                pos++; /* past the ',' (or the closing ']') */
            } else {
                int64_t e = (int64_t)k * nb + i;
                int64_t ra = raw_off[e];
                n = raw_off[e + 1] - ra;
                if (n > out_cap - w) {
                    return -1;
                }
                if (n + 16 <= out_cap - w && ra + n + 16 <= raws_end) {
                    copy_over(out + w, raws + ra, n);
                } else {
                    copy_short(out + w, raws + ra, n);
                }
                w += n;
            }
        }
        ends[i] = w;
    }
    if (floats > 0 && pos != text_len) {
        return -1; /* numbers left over: the text is not this block's */
    }
    return w;
}
