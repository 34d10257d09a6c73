/* Corner rows and trilinear weights of the multi-resolution hash grid (instant-NGP), float32.
 *
 * The native twin of mapping/language/field.py's torch corner computation (same rows, same weights);
 * built on first use through mapping/splat/native.py's load_library and called through ctypes.
 *
 * Layouts (row-major, contiguous): x (N, 3) points in the unit cube; res (L,) cells per side
 * of each level (float); dense (L,) 1 where the level is indexed densely; offsets (L,) first table
 * row of each level; idx (N, L, 8) int32 table rows and w (N, L, 8) weights of the 8 cell corners,
 * corner k = 4 * dx + 2 * dy + dz. The cell index is clamped to res - 1 so x = 1 interpolates onto
 * the last vertex with weight 1 instead of reaching one past it.
 */
#include <math.h>
#include <stdint.h>

void hash_corners(int64_t n0, int64_t n1, int64_t L, int64_t mask, const float *x, const float *res,
                  const uint8_t *dense, const int64_t *offsets, int32_t *idx, float *w) {
  const uint64_t primes[3] = {1u, 2654435761u, 805459861u};
  for (int64_t n = n0; n < n1; n++) {
    for (int64_t l = 0; l < L; l++) {
      const float r = res[l];
      int64_t cell[3];
      float frac[3];
      for (int a = 0; a < 3; a++) {
        const float p = x[3 * n + a] * r;
        float f = floorf(p);
        if (f > r - 1.0f) f = r - 1.0f;
        cell[a] = (int64_t)f;
        frac[a] = p - f;
      }
      const int64_t base = (n * L + l) * 8, r1 = (int64_t)r + 1;
      for (int k = 0; k < 8; k++) {
        const int64_t c0 = cell[0] + (k >> 2), c1 = cell[1] + ((k >> 1) & 1), c2 = cell[2] + (k & 1);
        int64_t row;
        if (dense[l]) {
          row = c0 + c1 * r1 + c2 * r1 * r1;
        } else {
          row = (int64_t)((((uint64_t)c0 * primes[0]) ^ ((uint64_t)c1 * primes[1]) ^ ((uint64_t)c2 * primes[2])) &
                          (uint64_t)mask);
        }
        idx[base + k] = (int32_t)(row + offsets[l]);
        w[base + k] = ((k >> 2) ? frac[0] : 1.0f - frac[0]) * (((k >> 1) & 1) ? frac[1] : 1.0f - frac[1]) *
                      ((k & 1) ? frac[2] : 1.0f - frac[2]);
      }
    }
  }
}

/* Backward of the corner sum out[m] = sum_k w[m, k] rows[idx[m, k]]: grad (R, F) += w g, for
 * idx (M, 8) int64 into the R rows, w (M, 8), g (M, F). Rows repeat across m: call it on one thread. */
void hash_corner_grad(int64_t m0, int64_t m1, int64_t F, const int64_t *idx, const float *w, const float *g,
                      float *grad) {
  for (int64_t m = m0; m < m1; m++) {
    const float *gm = g + m * F;
    for (int k = 0; k < 8; k++) {
      const float wk = w[m * 8 + k];
      float *row = grad + idx[m * 8 + k] * F;
      for (int64_t f = 0; f < F; f++) row[f] += wk * gm[f];
    }
  }
}
