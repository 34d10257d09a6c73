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

/* alpha of one Gaussian (mean uv[2], conic[3], opacity op) at pixel centre (px, py): clamped to
 * ALPHA_MAX; 0 when skipped (below ALPHA_MIN, or a padding slot with op <= 0). */
static inline float splat_alpha(float px, float py, const float *uv, const float *conic, float op) {
  if (op <= 0.0f) return 0.0f;
  const float dx = px - uv[0], dy = py - uv[1];
  const float power = -0.5f * (conic[0] * dx * dx + conic[2] * dy * dy) - conic[1] * dx * dy;
  float alpha = op * expf(power);
  if (alpha > ALPHA_MAX) alpha = ALPHA_MAX;
  return alpha < ALPHA_MIN ? 0.0f : alpha;
}

void blend_forward(int64_t t0, int64_t t1, int64_t P, int64_t M, int64_t C, const float *pix,
                   const float *uv, const float *conic, const float *opac, const float *values,
                   float *out, float *t_final, int32_t *n_used) {
  for (int64_t t = t0; t < t1; t++) {
    const float *uv_t = uv + t * M * 2, *co_t = conic + t * M * 3, *op_t = opac + t * M;
    const float *val_t = values + t * M * C;
    for (int64_t p = 0; p < P; p++) {
      const int64_t tp = t * P + p;
      const float px = pix[tp * 2], py = pix[tp * 2 + 1];
      float *o = out + tp * C;
      memset(o, 0, sizeof(float) * C);
      float tr = 1.0f;
      int32_t last = 0;
      for (int64_t m = 0; m < M; m++) {
        const float alpha = splat_alpha(px, py, uv_t + 2 * m, co_t + 3 * m, op_t[m]);
        if (alpha == 0.0f) continue;
        const float test = tr * (1.0f - alpha);
        if (test < T_MIN) break;
        const float w = alpha * tr;
        const float *f = val_t + m * C;
        for (int64_t k = 0; k < C; k++) o[k] += w * f[k];
        tr = test;
        last = (int32_t)(m + 1);
      }
      t_final[tp] = tr;
      n_used[tp] = last;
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
    for (int64_t p = 0; p < P; p++) {
      const int64_t tp = t * P + p;
      const float px = pix[tp * 2], py = pix[tp * 2 + 1];
      const float *g = g_out + tp * C;
      const float t_fin = t_final[tp];
      const float gt_term = g_t[tp] * t_fin;
      float tr = t_fin;     /* transmittance behind Gaussian m (after it) */
      float behind = 0.0f;  /* sum over composited i > m of w_i (g . f_i) */
      for (int64_t m = (int64_t)n_used[tp] - 1; m >= 0; m--) {
        const float op = op_t[m];
        if (op <= 0.0f) continue;
        const float dx = px - uv_t[2 * m], dy = py - uv_t[2 * m + 1];
        const float a = co_t[3 * m], b = co_t[3 * m + 1], c = co_t[3 * m + 2];
        const float power = -0.5f * (a * dx * dx + c * dy * dy) - b * dx * dy;
        const float gauss = expf(power);
        const float alpha_raw = op * gauss;
        const float alpha = alpha_raw > ALPHA_MAX ? ALPHA_MAX : alpha_raw;
        if (alpha < ALPHA_MIN) continue;
        const float one_minus = 1.0f - alpha;
        const float tr_before = tr / one_minus;
        const float w = alpha * tr_before;
        const float *f = val_t + m * C;
        float *gv = gval_t + m * C;
        float gf = 0.0f;
        for (int64_t k = 0; k < C; k++) {
          gf += g[k] * f[k];
          gv[k] += w * g[k];
        }
        /* out = sum_i a_i T_i f_i: d/d a_m = T_m f_m - (sum_{i>m} w_i f_i) / (1 - a_m); T_final too. */
        const float g_a = tr_before * gf - (behind + gt_term) / one_minus;
        behind += w * gf;
        tr = tr_before;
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
