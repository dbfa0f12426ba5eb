#include "core/blue_noise.h"

#include <cmath>
#include <cstdint>
#include <vector>

namespace voxray {

namespace {

// Ulichney's void-and-cluster method on a torus. Written here because no Debian
// package ships a blue-noise generator; the table is small and built in ~50 ms.
class VoidAndCluster {
 public:
  static constexpr int N = kBlueNoiseSize;
  static constexpr int kCount = N * N;

  VoidAndCluster() : kernel_(kCount), energy_(kCount, 0.0), on_(kCount, false) {
    const double sigma = 1.5;
    for (int y = 0; y < N; ++y)
      for (int x = 0; x < N; ++x) {
        int dx = std::min(x, N - x), dy = std::min(y, N - y);
        kernel_[y * N + x] = std::exp(-(dx * dx + dy * dy) / (2 * sigma * sigma));
      }
  }

  std::array<float, kCount> build() {
    std::vector<int> rank(kCount, -1);
    // 1. A random initial pattern of ~10% points, relaxed until it is evenly spread.
    std::uint32_t state = 12345u;
    auto next = [&state] {
      state = state * 1664525u + 1013904223u;
      return state >> 8;
    };
    const int initial = kCount / 10;
    for (int placed = 0; placed < initial;) {
      int p = int(next() % kCount);
      if (!on_[p]) {
        set(p, true);
        ++placed;
      }
    }
    for (int iter = 0; iter < 4 * kCount; ++iter) {
      int cluster = tightestCluster();
      set(cluster, false);
      int gap = largestVoid();
      set(gap, true);
      if (gap == cluster) break;
    }
    std::vector<bool> prototype = on_;
    std::vector<double> prototype_energy = energy_;
    // 2. Ranks below `initial`: remove points from the tightest cluster down.
    for (int r = initial - 1; r >= 0; --r) {
      int cluster = tightestCluster();
      set(cluster, false);
      rank[cluster] = r;
    }
    // 3. Ranks from `initial` up: fill the largest void, starting from the prototype.
    on_ = prototype;
    energy_ = prototype_energy;
    for (int r = initial; r < kCount; ++r) {
      int gap = largestVoid();
      set(gap, true);
      rank[gap] = r;
    }
    std::array<float, kCount> out{};
    for (int i = 0; i < kCount; ++i) out[i] = (float(rank[i]) + 0.5f) / float(kCount);
    return out;
  }

 private:
  void set(int p, bool on) {
    on_[p] = on;
    double sign = on ? 1.0 : -1.0;
    int px = p % N, py = p / N;
    for (int y = 0; y < N; ++y) {
      int ky = ((y - py) % N + N) % N;
      for (int x = 0; x < N; ++x) {
        int kx = ((x - px) % N + N) % N;
        energy_[y * N + x] += sign * kernel_[ky * N + kx];
      }
    }
  }
  int tightestCluster() const {
    int best = -1;
    for (int i = 0; i < kCount; ++i)
      if (on_[i] && (best < 0 || energy_[i] > energy_[best])) best = i;
    return best;
  }
  int largestVoid() const {
    int best = -1;
    for (int i = 0; i < kCount; ++i)
      if (!on_[i] && (best < 0 || energy_[i] < energy_[best])) best = i;
    return best;
  }

  std::vector<double> kernel_, energy_;
  std::vector<bool> on_;
};

}  // namespace

const std::array<float, kBlueNoiseSize * kBlueNoiseSize>& blueNoise() {
  static const std::array<float, kBlueNoiseSize * kBlueNoiseSize> table = VoidAndCluster().build();
  return table;
}

}  // namespace voxray
