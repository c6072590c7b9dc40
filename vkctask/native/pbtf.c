/* pbtf: a part's /tf messages (foxglove.FrameTransforms in protobuf, vkctask/log/protobuf.py)
 * of one layout, in one pass.
 *
 * A layout is one message's bytes for fixed frame ids and fixed byte lengths of the
 * timestamp's two varints (seconds, nanoseconds): every field written, each double as its 8
 * little-endian bytes. Only the doubles and the varints' bytes change from tick to tick.
 * Message i (of n, each `size` bytes, back to back in `out`) is the template with
 *
 *   - the 8 bytes of values[i * ndoubles + j] at dbl_off[j], j < ndoubles (frames * 7);
 *   - the varint of sec[i] (exactly len_sec bytes) at stamp_off[k] and the varint of
 *     nsec[i] (exactly len_nsec bytes) at stamp_off[k] + len_sec + 1, k < frames.
 *
 * The numpy path (_Layout.encode) builds the same bytes with one indexed assignment.
 * Returns the bytes written (n * size), -1 if an offset runs past the message or a time's
 * varint is not of the layout's length (nothing is written out of bounds either way), -2
 * on a big-endian machine (the doubles' bytes would be the wrong way round: the numpy path,
 * which writes "<f8", runs instead).
 */
#include <stdint.h>
#include <string.h>

/* The varint of x into dst; returns its length (1 .. 10). */
static int varint(uint64_t x, uint8_t *dst) {
    int n = 0;
    while (x > 0x7F) {
        dst[n++] = (uint8_t)(x & 0x7F) | 0x80;
        x >>= 7;
    }
    dst[n++] = (uint8_t)x;
    return n;
}

int64_t vkc_pbtf(const uint8_t *tmpl, int64_t size, int64_t n, const double *values,
                 int64_t ndoubles, const int64_t *dbl_off, const uint64_t *sec,
                 const uint64_t *nsec, int64_t len_sec, int64_t len_nsec,
                 const int64_t *stamp_off, int64_t frames, uint8_t *out) {
    const uint16_t one = 1;
    if (*(const uint8_t *)&one != 1) {
        return -2;
    }
    if (size < 0 || n < 0 || len_sec < 1 || len_sec > 10 || len_nsec < 1 || len_nsec > 10) {
        return -1;
    }
    for (int64_t j = 0; j < ndoubles; j++) {
        if (dbl_off[j] < 0 || dbl_off[j] + 8 > size) {
            return -1;
        }
    }
    for (int64_t k = 0; k < frames; k++) {
        if (stamp_off[k] < 0 || stamp_off[k] + len_sec + 1 + len_nsec > size) {
            return -1;
        }
    }
    for (int64_t i = 0; i < n; i++) {
        uint8_t s[10], ns[10];
        if (varint(sec[i], s) != len_sec || varint(nsec[i], ns) != len_nsec) {
            return -1;
        }
        uint8_t *m = out + i * size;
        memcpy(m, tmpl, (size_t)size);
        const double *v = values + i * ndoubles;
        for (int64_t j = 0; j < ndoubles; j++) {
            memcpy(m + dbl_off[j], v + j, 8);
        }
        for (int64_t k = 0; k < frames; k++) {
            memcpy(m + stamp_off[k], s, (size_t)len_sec);
            memcpy(m + stamp_off[k] + len_sec + 1, ns, (size_t)len_nsec);
        }
    }
    return n * size;
}
