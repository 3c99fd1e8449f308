#include "segment/chan_vese.h"

#include "core/errors.h"
#include "core/timer.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

namespace ctmesh::segment {
namespace {

[[noreturn]] void bad(const std::string& field, double value, const std::string& rule) {
  std::ostringstream os;
  os << "ChanVeseParams." << field << " = " << value << ": must be " << rule;
  throw InvalidParameter(os.str());
}

/// Means of u over φ >= 0 and φ < 0; a side with no pixel keeps the previous value.
void region_means(const float* u, const float* phi, const unsigned char* active, std::size_t n, double& c1,
                  double& c2) {
  double s1 = 0, s2 = 0;
  std::size_t n1 = 0, n2 = 0;
  for (std::size_t p = 0; p < n; ++p) {
    if (active && !active[p]) continue;
    if (phi[p] >= 0.0f) {
      s1 += u[p];
      ++n1;
    } else {
      s2 += u[p];
      ++n2;
    }
  }
  if (n1 > 0) c1 = s1 / static_cast<double>(n1);
  if (n2 > 0) c2 = s2 / static_cast<double>(n2);
}

}  // namespace

void ChanVeseParams::validate() const {
  if (!(std::isfinite(lambda1) && lambda1 >= 0)) bad("lambda1", lambda1, "finite and >= 0");
  if (!(std::isfinite(lambda2) && lambda2 >= 0)) bad("lambda2", lambda2, "finite and >= 0");
  if (!(std::isfinite(mu) && mu >= 0)) bad("mu", mu, "finite and >= 0");
  if (!std::isfinite(nu)) bad("nu", nu, "finite");
  if (!(std::isfinite(dt) && dt > 0)) bad("dt", dt, "finite and > 0");
  if (iterations < 1) bad("iterations", iterations, ">= 1");
  if (!(std::isfinite(epsilon_px) && epsilon_px > 0)) bad("epsilon_px", epsilon_px, "finite and > 0");
  if (!(std::isfinite(eta) && eta > 0)) bad("eta", eta, "finite and > 0");
  if (!(std::isfinite(tolerance_px) && tolerance_px >= 0)) bad("tolerance_px", tolerance_px, "finite and >= 0");
}

ChanVeseSliceStats chan_vese_2d(const float* u, int w, int h, float* phi, const ChanVeseParams& params,
                                const unsigned char* active) {
  params.validate();
  if (w < 1 || h < 1 || u == nullptr || phi == nullptr)
    throw InvalidParameter("chan_vese_2d: image size " + std::to_string(w) + "x" + std::to_string(h) +
                           " must be at least 1x1 with non-null buffers");
  Stopwatch clock;
  const std::size_t n = static_cast<std::size_t>(w) * static_cast<std::size_t>(h);
  std::vector<char> initial_inside(n);
  for (std::size_t p = 0; p < n; ++p) initial_inside[p] = phi[p] >= 0.0f;

  const double l1 = params.lambda1, l2 = params.lambda2, mu = params.mu, nu = params.nu;
  const double eps = params.epsilon_px, eta = params.eta;
  // δ_ε(φ)·dt folded into one factor: dt·ε/π / (ε² + φ²).
  const double delta_scale = params.dt * eps / M_PI;
  const double eps2 = eps * eps;

  std::size_t n_active = n;
  if (active) n_active = static_cast<std::size_t>(std::count_if(active, active + n, [](unsigned char a) { return a != 0; }));
  ChanVeseSliceStats st;
  double c1 = 0, c2 = 0;
  region_means(u, phi, active, n, c1, c2);
  for (int it = 0; it < params.iterations; ++it) {
    double sum_sq = 0;
    for (int y = 0; y < h; ++y) {
      float* row = phi + static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
      // Replicated borders: a missing neighbour is the centre pixel itself.
      const float* up = y > 0 ? row - w : row;         // N (y - 1)
      const float* down = y + 1 < h ? row + w : row;   // S (y + 1)
      const float* urow = u + static_cast<std::size_t>(y) * static_cast<std::size_t>(w);
      const unsigned char* arow = active ? active + static_cast<std::size_t>(y) * static_cast<std::size_t>(w) : nullptr;
      for (int x = 0; x < w; ++x) {
        if (arow && !arow[x]) continue;
        const double p0 = row[x];
        const double pE = x + 1 < w ? row[x + 1] : p0;
        const double pW = x > 0 ? row[x - 1] : p0;
        const double pN = up == row ? p0 : up[x];
        const double pS = down == row ? p0 : down[x];
        const double dy = 0.5 * (pN - pS), dx = 0.5 * (pE - pW);
        const double CE = 1.0 / std::sqrt(eta + (pE - p0) * (pE - p0) + dy * dy);
        const double CW = 1.0 / std::sqrt(eta + (p0 - pW) * (p0 - pW) + dy * dy);
        const double CN = 1.0 / std::sqrt(eta + dx * dx + (pN - p0) * (pN - p0));
        const double CS = 1.0 / std::sqrt(eta + dx * dx + (p0 - pS) * (p0 - pS));
        const double D = delta_scale / (eps2 + p0 * p0);
        const double v = urow[x];
        const double fit = -nu - l1 * (v - c1) * (v - c1) + l2 * (v - c2) * (v - c2);
        const double num = p0 + D * (mu * (CE * pE + CW * pW + CN * pN + CS * pS) + fit);
        const double den = 1.0 + D * mu * (CE + CW + CN + CS);
        const double p1 = num / den;
        row[x] = static_cast<float>(p1);
        sum_sq += (p1 - p0) * (p1 - p0);
      }
    }
    region_means(u, phi, active, n, c1, c2);
    st.iterations = it + 1;
    st.rms_change_px = n_active ? std::sqrt(sum_sq / static_cast<double>(n_active)) : 0.0;
    if (params.tolerance_px > 0 && st.iterations >= 2 && st.rms_change_px <= params.tolerance_px) break;
  }
  if (c1 < c2) {
    for (std::size_t p = 0; p < n; ++p)
      if (!active || active[p]) phi[p] = -phi[p];
    std::swap(c1, c2);
    st.negated = true;
  }
  for (std::size_t p = 0; p < n; ++p)
    if ((phi[p] >= 0.0f) != static_cast<bool>(initial_inside[p])) ++st.sign_changes;
  st.c1 = c1;
  st.c2 = c2;
  st.seconds = clock.seconds();
  return st;
}

}  // namespace ctmesh::segment
