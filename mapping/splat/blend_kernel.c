/* Per-pixel front-to-back compositing of depth-sorted 2D Gaussians and its exact backward, float32.
 *
 * The native twin of mapping/splat/blend.py's torch kernels (same inputs, outputs, rules and
 * gradients); built on first use by mapping/splat/native.py and called through ctypes (which
 * releases the GIL, so Python threads can run disjoint tile ranges [t0, t1) in parallel).
 *
 * Layouts (row-major, contiguous): pix (T, P, 2); uv (T, M, 2); conic (T, M, 3) = (a, b, c) of
 * [[a, b], [b, c]]; opac (T, M); values (T, M, C); out (T, P, C); t_final (T, P); n_used (T, P)
 * = 1 + index of the last Gaussian composited at that pixel (0 = none).
 * Rules (3DGS): alpha = min(opac * exp(power), 0.99); skip alpha < 1/255; stop before the Gaussian
 * that would push the transmittance below 1e-4. Gradients are zero where alpha was clamped/skipped.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#define ALPHA_MIN (1.0f / 255.0f)
#define ALPHA_MAX 0.99f
#define T_MIN 1e-4f
/* Below this exponent alpha = op * exp(power) < ALPHA_MIN for any op <= 1 (ln(1/255) = -5.54126,
 * less a margin far above expf's rounding): most (pixel, Gaussian) pairs of a tile are this far out
 * of the Gaussian, and skipping their expf is the same rule, only cheaper. */
#define POWER_MIN -5.5414f

/* alpha of one Gaussian (mean uv[2], conic[3], opacity op) at pixel centre (px, py): clamped to
 * ALPHA_MAX; 0 when skipped (below ALPHA_MIN, or a padding slot with op <= 0). */
static inline float splat_alpha(float px, float py, const float *uv, const float *conic, float op) {
  if (op <= 0.0f) return 0.0f;
  const float dx = px - uv[0], dy = py - uv[1];
  const float power = -0.5f * (conic[0] * dx * dx + conic[2] * dy * dy) - conic[1] * dx * dy;
  if (power < POWER_MIN && op <= 1.0f) return 0.0f;
  float alpha = op * expf(power);
  if (alpha > ALPHA_MAX) alpha = ALPHA_MAX;
  return alpha < ALPHA_MIN ? 0.0f : alpha;
}

/* Pixels are processed LANES at a time (consecutive pixels of a tile: two rows of a 16-px tile;
 * measured on real map views, 32 lanes ran 1.2x faster than 8 and as fast as 64): the exponents of one
 * Gaussian at all lanes are computed together (the compiler vectorizes these loops), and a Gaussian
 * far from every lane (the common case in a full tile list) costs one vector test instead of LANES
 * scalar ones. Each lane keeps its own transmittance and stop, with the scalar rules and the same
 * arithmetic per pixel, so the result is the per-pixel loop's, bit for bit. */
#define LANES 32

/* Exponents at lanes [0, n) of pixel centres (px, py) for the Gaussian at uv, conic; returns whether
 * any lane flagged in live reaches POWER_MIN (lanes past n are never live). */
static inline int lane_powers(const float *px, const float *py, const float *uv, const float *conic,
                              const int *live, float *power) {
  const float ux = uv[0], uy = uv[1], a = conic[0], b = conic[1], c = conic[2];
  int any = 0;
  for (int l = 0; l < LANES; l++) {
    const float dx = px[l] - ux, dy = py[l] - uy;
    power[l] = -0.5f * (a * dx * dx + c * dy * dy) - b * dx * dy;
    any |= live[l] & (power[l] >= POWER_MIN);
  }
  return any;
}

void blend_forward(int64_t t0, int64_t t1, int64_t P, int64_t M, int64_t C, const float *pix,
                   const float *uv, const float *conic, const float *opac, const float *values,
                   float *out, float *t_final, int32_t *n_used) {
  for (int64_t t = t0; t < t1; t++) {
    const float *uv_t = uv + t * M * 2, *co_t = conic + t * M * 3, *op_t = opac + t * M;
    const float *val_t = values + t * M * C;
    for (int64_t p0 = 0; p0 < P; p0 += LANES) {
      const int n = (int)(P - p0 < LANES ? P - p0 : LANES);
      float px[LANES], py[LANES], tr[LANES], power[LANES];
      int live[LANES], last[LANES], n_live = n;
      for (int l = 0; l < LANES; l++) {
        const int64_t tp = t * P + p0 + (l < n ? l : 0);
        px[l] = pix[tp * 2];
        py[l] = pix[tp * 2 + 1];
        tr[l] = 1.0f;
        live[l] = l < n;
        last[l] = 0;
      }
      memset(out + (t * P + p0) * C, 0, sizeof(float) * C * n);
      for (int64_t m = 0; m < M && n_live > 0; m++) {
        const float op = op_t[m];
        if (op <= 0.0f) continue;
        if (!lane_powers(px, py, uv_t + 2 * m, co_t + 3 * m, live, power) && op <= 1.0f) continue;
        const float *f = val_t + m * C;
        for (int l = 0; l < n; l++) {
          if (!live[l] || (power[l] < POWER_MIN && op <= 1.0f)) continue;
          float alpha = op * expf(power[l]);
          if (alpha > ALPHA_MAX) alpha = ALPHA_MAX;
          if (alpha < ALPHA_MIN) continue;
          const float test = tr[l] * (1.0f - alpha);
          if (test < T_MIN) {
            live[l] = 0;
            n_live--;
            continue;
          }
          const float w = alpha * tr[l];
          float *o = out + (t * P + p0 + l) * C;
          for (int64_t k = 0; k < C; k++) o[k] += w * f[k];
          tr[l] = test;
          last[l] = (int32_t)(m + 1);
        }
      }
      for (int l = 0; l < n; l++) {
        t_final[t * P + p0 + l] = tr[l];
        n_used[t * P + p0 + l] = last[l];
      }
    }
  }
}

/* Gradient outputs (g_uv (T, M, 2), g_conic (T, M, 3), g_opac (T, M), g_values (T, M, C)) must be
 * zero on entry; each tile writes only its own rows, so disjoint tile ranges never race. */
void blend_backward(int64_t t0, int64_t t1, int64_t P, int64_t M, int64_t C, const float *pix,
                    const float *uv, const float *conic, const float *opac, const float *values,
                    const float *t_final, const int32_t *n_used, const float *g_out, const float *g_t,
                    float *g_uv, float *g_conic, float *g_opac, float *g_values) {
  for (int64_t t = t0; t < t1; t++) {
    const float *uv_t = uv + t * M * 2, *co_t = conic + t * M * 3, *op_t = opac + t * M;
    const float *val_t = values + t * M * C;
    float *guv_t = g_uv + t * M * 2, *gco_t = g_conic + t * M * 3, *gop_t = g_opac + t * M;
    float *gval_t = g_values + t * M * C;
    for (int64_t p0 = 0; p0 < P; p0 += LANES) {
      const int n = (int)(P - p0 < LANES ? P - p0 : LANES);
      float px[LANES], py[LANES], tr[LANES], behind[LANES], gt_term[LANES], power[LANES];
      int nu[LANES], live[LANES];
      int64_t m_top = 0;
      for (int l = 0; l < LANES; l++) {
        const int64_t tp = t * P + p0 + (l < n ? l : 0);
        px[l] = pix[tp * 2];
        py[l] = pix[tp * 2 + 1];
        nu[l] = l < n ? n_used[tp] : 0;
        tr[l] = t_final[tp];        /* transmittance behind Gaussian m (after it) */
        behind[l] = 0.0f;           /* sum over composited i > m of w_i (g . f_i) */
        gt_term[l] = g_t[tp] * t_final[tp];
        if (nu[l] > m_top) m_top = nu[l];
      }
      for (int64_t m = m_top - 1; m >= 0; m--) {
        const float op = op_t[m];
        if (op <= 0.0f) continue;
        for (int l = 0; l < LANES; l++) live[l] = m < nu[l];
        if (!lane_powers(px, py, uv_t + 2 * m, co_t + 3 * m, live, power) && op <= 1.0f) continue;
        const float ux = uv_t[2 * m], uy = uv_t[2 * m + 1];
        const float a = co_t[3 * m], b = co_t[3 * m + 1], c = co_t[3 * m + 2];
        const float *f = val_t + m * C;
        float *gv = gval_t + m * C;
        for (int l = 0; l < n; l++) {
          if (!live[l] || (power[l] < POWER_MIN && op <= 1.0f)) continue;
          const float dx = px[l] - ux, dy = py[l] - uy;
          const float gauss = expf(power[l]);
          const float alpha_raw = op * gauss;
          const float alpha = alpha_raw > ALPHA_MAX ? ALPHA_MAX : alpha_raw;
          if (alpha < ALPHA_MIN) continue;
          const float one_minus = 1.0f - alpha;
          const float tr_before = tr[l] / one_minus;
          const float w = alpha * tr_before;
          const float *g = g_out + (t * P + p0 + l) * C;
          float gf = 0.0f;
          for (int64_t k = 0; k < C; k++) {
            gf += g[k] * f[k];
            gv[k] += w * g[k];
          }
          /* out = sum_i a_i T_i f_i: d/d a_m = T_m f_m - (sum_{i>m} w_i f_i) / (1 - a_m); T_final too. */
          const float g_a = tr_before * gf - (behind[l] + gt_term[l]) / one_minus;
          behind[l] += w * gf;
          tr[l] = tr_before;
          if (alpha_raw < ALPHA_MAX) {
            gop_t[m] += g_a * gauss;
            const float g_pow = g_a * alpha_raw;
            guv_t[2 * m] += g_pow * (a * dx + b * dy);
            guv_t[2 * m + 1] += g_pow * (c * dy + b * dx);
            gco_t[3 * m] += -0.5f * g_pow * dx * dx;
            gco_t[3 * m + 1] += -g_pow * dx * dy;
            gco_t[3 * m + 2] += -0.5f * g_pow * dy * dy;
          }
        }
      }
    }
  }
}

/* Blend weights w = alpha * T of the Gaussians composited at P chosen pixels, front to back, by the
 * forward's rules: pix (P, 2) pixel centres; tile (P,) the tile of each pixel (row of uv/conic/opac);
 * out_slot (P, K) int32 slots (index along M) and out_w (P, K) of the first K composited Gaussians,
 * count (P,) how many were written, t_final (P,) the transmittance after the last composited one
 * (including any beyond K, so 1 - t_final is the forward's alpha). */
void blend_weights(int64_t p0, int64_t p1, int64_t M, int64_t K, const float *pix, const int64_t *tile,
                   const float *uv, const float *conic, const float *opac, int32_t *out_slot,
                   float *out_w, int32_t *count, float *t_final) {
  for (int64_t p = p0; p < p1; p++) {
    const int64_t t = tile[p];
    const float *uv_t = uv + t * M * 2, *co_t = conic + t * M * 3, *op_t = opac + t * M;
    const float px = pix[p * 2], py = pix[p * 2 + 1];
    int32_t *slot = out_slot + p * K;
    float *wout = out_w + p * K;
    float tr = 1.0f;
    int32_t n = 0;
    for (int64_t m = 0; m < M; m++) {
      const float alpha = splat_alpha(px, py, uv_t + 2 * m, co_t + 3 * m, op_t[m]);
      if (alpha == 0.0f) continue;
      const float test = tr * (1.0f - alpha);
      if (test < T_MIN) break;
      if (n < K) {
        slot[n] = (int32_t)m;
        wout[n] = alpha * tr;
        n++;
      }
      tr = test;
    }
    count[p] = n;
    t_final[p] = tr;
  }
}
