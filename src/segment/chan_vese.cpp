#include "segment/chan_vese.h"

#include "core/errors.h"
#include "core/timer.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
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
  if (stable_sweeps < 0) bad("stable_sweeps", stable_sweeps, ">= 0");
}

ChanVeseSliceStats chan_vese_2d(const float* u, int w, int h, float* phi, const ChanVeseParams& params,
                                const unsigned char* active) {
  params.validate();
  if (w < 1 || h < 1 || u == nullptr || phi == nullptr ||
      static_cast<std::size_t>(w) * static_cast<std::size_t>(h) > UINT32_MAX)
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

  // The pixels to evolve, in raster order (Gauss–Seidel order), with their border flags.
  // Walking this list instead of the full rectangle keeps the cost proportional to the band.
  struct Px {
    std::uint32_t idx;
    std::uint8_t border;  // bit 0: no E, 1: no W, 2: no N (y - 1), 3: no S (y + 1)
  };
  std::vector<Px> px;
  px.reserve(active ? n / 4 : n);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const std::size_t p = static_cast<std::size_t>(x) + static_cast<std::size_t>(w) * static_cast<std::size_t>(y);
      if (active && !active[p]) continue;
      const std::uint8_t b = static_cast<std::uint8_t>((x + 1 >= w ? 1 : 0) | (x == 0 ? 2 : 0) | (y == 0 ? 4 : 0) |
                                                       (y + 1 >= h ? 8 : 0));
      px.push_back({static_cast<std::uint32_t>(p), b});
    }
  const auto means = [&](double& c1, double& c2) {
    double s1 = 0, s2 = 0;
    std::size_t n1 = 0;
    for (const Px& q : px) {
      if (phi[q.idx] >= 0.0f) {
        s1 += u[q.idx];
        ++n1;
      } else {
        s2 += u[q.idx];
      }
    }
    if (n1 > 0) c1 = s1 / static_cast<double>(n1);  // an empty side keeps its previous mean
    if (n1 < px.size()) c2 = s2 / static_cast<double>(px.size() - n1);
  };

  ChanVeseSliceStats st;
  double c1 = 0, c2 = 0;
  means(c1, c2);
  const std::ptrdiff_t W = w;
  int stable = 0;
  for (int it = 0; it < params.iterations; ++it) {
    double sum_sq = 0;
    std::size_t flips = 0;
    for (const Px& q : px) {
      float* c = phi + q.idx;
      const double p0 = *c;
      // Replicated borders: a missing neighbour is the centre pixel itself.
      const double pE = (q.border & 1) ? p0 : c[1];
      const double pW = (q.border & 2) ? p0 : c[-1];
      const double pN = (q.border & 4) ? p0 : c[-W];
      const double pS = (q.border & 8) ? p0 : c[W];
      const double dy = 0.5 * (pN - pS), dx = 0.5 * (pE - pW);
      const double CE = 1.0 / std::sqrt(eta + (pE - p0) * (pE - p0) + dy * dy);
      const double CW = 1.0 / std::sqrt(eta + (p0 - pW) * (p0 - pW) + dy * dy);
      const double CN = 1.0 / std::sqrt(eta + dx * dx + (pN - p0) * (pN - p0));
      const double CS = 1.0 / std::sqrt(eta + dx * dx + (p0 - pS) * (p0 - pS));
      const double D = delta_scale / (eps2 + p0 * p0);
      const double v = u[q.idx];
      const double fit = -nu - l1 * (v - c1) * (v - c1) + l2 * (v - c2) * (v - c2);
      const double num = p0 + D * (mu * (CE * pE + CW * pW + CN * pN + CS * pS) + fit);
      const double den = 1.0 + D * mu * (CE + CW + CN + CS);
      const double p1 = num / den;
      *c = static_cast<float>(p1);
      sum_sq += (p1 - p0) * (p1 - p0);
      flips += (p0 >= 0.0) != (static_cast<float>(p1) >= 0.0f);
    }
    means(c1, c2);
    st.iterations = it + 1;
    st.rms_change_px = px.empty() ? 0.0 : std::sqrt(sum_sq / static_cast<double>(px.size()));
    if (flips > 0) {
      st.last_flip_sweep = it + 1;
      stable = 0;
    } else {
      ++stable;
    }
    if (params.tolerance_px > 0 && st.iterations >= 2 && st.rms_change_px <= params.tolerance_px) break;
    if (params.stable_sweeps > 0 && stable >= params.stable_sweeps) break;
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
