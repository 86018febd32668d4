// Shared by the rope fit tests: the rope acceptance chain.
#pragma once

#include <Eigen/Core>
#include <cmath>

#include "fit/rope_fit.h"

namespace pinnbake::fit::test {

constexpr int kNodes = 8;
constexpr double kSegment = 0.25, kLength = kSegment * (kNodes - 1);

// 8 nodes hanging straight along -y from (0, 2, 0), the top swinging sideways x = A (1 - cos(pi t)) over
// 2 s (starting at rest), every node starting at rest.
inline RopeProblem test_chain(double amplitude = 0.25) {
  RopeProblem p;
  p.rest.assign(kNodes - 1, kSegment);
  for (int i = 0; i < kNodes; ++i) {
    p.start.x.push_back(Eigen::Vector3d(0, 2 - kSegment * i, 0));
    p.start.v.push_back(Eigen::Vector3d::Zero());
  }
  p.top = [amplitude](double t, Eigen::Vector3d* x, Eigen::Vector3d* v) {
    *x = Eigen::Vector3d(amplitude * (1 - std::cos(M_PI * t)), 2, 0);
    *v = Eigen::Vector3d(amplitude * M_PI * std::sin(M_PI * t), 0, 0);
  };
  p.start_time = 0;
  p.end_time = 2;
  return p;
}

}  // namespace pinnbake::fit::test
