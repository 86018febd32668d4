#include "gltf/track.h"

#include <gtest/gtest.h>

namespace pinnbake::gltf {
namespace {

TEST(Track, PathsAndInterpolationsRoundTripTheirNames) {
  for (Path p : {Path::translation, Path::rotation, Path::scale, Path::weights}) EXPECT_EQ(parse_path(to_string(p)), p);
  EXPECT_EQ(parse_path("pointer"), std::nullopt);
  EXPECT_STREQ(to_string(Interpolation::cubic), "CUBICSPLINE");
}

struct Pair {
  double start = 0, end = 0;
};

// Out of line, from values the compiler cannot see: the two roundings are what its vectorizer packs.
[[gnu::noinline]] Pair rounded(const double* x) {
  Pair p;
  p.start = as_float32(x[0]);
  p.end = as_float32(x[1]);
  return p;
}

// Regression: GCC 12's basic-block SLP vectorizer packed two adjacent as_float32 into one vector and
// dropped their rounding, so a clip's end came back as the double it was and the keys as written (float)
// fell outside it. CMakeLists.txt turns that pass off for GCC 12; this fails with it on (-O2 and up).
TEST(Track, RegressionTwoAdjacentFloat32RoundingsAreBothKept) {
  volatile double a = 5.2474244592732902, b = 1.1;
  const double x[2] = {a, b};
  const Pair p = rounded(x);
  EXPECT_EQ(p.start, 5.2474246025085449);
  EXPECT_EQ(p.end, static_cast<double>(1.1f));
}

}  // namespace
}  // namespace pinnbake::gltf
