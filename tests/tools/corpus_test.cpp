// tools/corpus.h: the corpus the trainers are judged on must be the same tracks on every run and machine,
// of every kind it documents, with key counts and durations in its documented ranges.
#include "corpus.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>

namespace pinnbake::corpus {
namespace {

bool same(const Track& a, const Track& b) {
  if (a.name != b.name || a.kind != b.kind || a.rotation != b.rotation || a.gravity != b.gravity || a.learn_anchor != b.learn_anchor ||
      a.problem.start != b.problem.start || a.problem.end != b.problem.end || a.problem.keys.size() != b.problem.keys.size())
    return false;
  for (std::size_t i = 0; i < a.problem.keys.size(); ++i) {
    const fit::Key &x = a.problem.keys[i], &y = b.problem.keys[i];
    if (x.time != y.time || x.position.has_value() != y.position.has_value() || x.velocity.has_value() != y.velocity.has_value()) return false;
    if (x.position && *x.position != *y.position) return false;
    if (x.velocity && *x.velocity != *y.velocity) return false;
  }
  return true;
}

// Seeded: two calls give bit-identical tracks (the generator has no state outside the seed and uses no
// std distribution, whose output differs between standard libraries).
TEST(Corpus, TheSameSeedsGiveBitIdenticalTracks) {
  const std::vector<Track> a = tracks(3, 2), b = tracks(3, 2);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_TRUE(same(a[i], b[i])) << a[i].name;
}

// The generator is splitmix64, bit for bit (its reference outputs for the seed 1234567): the same corpus on
// every machine and compiler, and a change to it, which changes every figure measured on the corpus, is
// seen here.
TEST(Corpus, SplitmixIsTheReferenceSequence) {
  Rng r(1234567);
  EXPECT_EQ(r.next(), 6457827717110365317ull);
  EXPECT_EQ(r.next(), 3203168211198807973ull);
  EXPECT_EQ(r.next(), 9817491932198370423ull);
}

TEST(Corpus, DifferentSeedsGiveDifferentTracks) {
  const Track a = make_track(Kind::two_springs, 1, false), b = make_track(Kind::two_springs, 2, false);
  EXPECT_FALSE(same(a, b));
  // The rotation track of a seed is not the translation track's.
  EXPECT_NE(make_track(Kind::damped, 1, true).problem.end, make_track(Kind::damped, 1, false).problem.end);
}

// Every documented kind is there, rotations only of the kinds the torsional spring has (no gravity, no
// anchor), names unique, and each kind's marks: gravity tracks carry gravity, anchor tracks a learned
// anchor, CUBICSPLINE tracks a tangent at every key and nothing else a velocity key.
TEST(Corpus, EveryKindIsPresentWithItsSettings) {
  const std::vector<Track> all = tracks(2, 2);
  ASSERT_EQ(all.size(), 6u * 2 + 4u * 2);
  std::set<Kind> translation, rotation;
  std::set<std::string> names;
  for (const Track& t : all) {
    (t.rotation ? rotation : translation).insert(t.kind);
    EXPECT_TRUE(names.insert(t.name).second) << t.name;
    const bool gravity = t.gravity != std::array<double, 3>{0, 0, 0};
    EXPECT_EQ(gravity, t.kind == Kind::gravity) << t.name;
    EXPECT_EQ(t.learn_anchor, t.kind == Kind::anchor) << t.name;
    for (const fit::Key& k : t.problem.keys) {
      EXPECT_TRUE(k.position.has_value()) << t.name;
      EXPECT_EQ(k.velocity.has_value(), t.kind == Kind::cubicspline) << t.name;
    }
  }
  EXPECT_EQ(translation, (std::set<Kind>{Kind::two_springs, Kind::hand_placed, Kind::damped, Kind::gravity, Kind::cubicspline, Kind::anchor}));
  EXPECT_EQ(rotation, (std::set<Kind>{Kind::two_springs, Kind::hand_placed, Kind::damped, Kind::cubicspline}));
}

// 3 to 40 keys at irregular, strictly increasing times over 0.5 to 10 s, the first at the clip's start and
// the last at its end, no two closer than a fortieth of the mean gap; over a few hundred tracks both ends
// of each range are reached (not one narrow corner of it).
TEST(Corpus, KeyCountsAndDurationsAreInTheDocumentedRanges) {
  const std::vector<Track> all = tracks(40, 15);
  ASSERT_EQ(all.size(), 6u * 40 + 4u * 15);
  std::size_t fewest = 100, most = 0;
  double shortest = 100, longest = 0;
  for (const Track& t : all) {
    const auto& keys = t.problem.keys;
    ASSERT_GE(keys.size(), 3u) << t.name;
    ASSERT_LE(keys.size(), 40u) << t.name;
    const double duration = t.problem.end - t.problem.start;
    EXPECT_GE(duration, 0.5) << t.name;
    EXPECT_LE(duration, 10) << t.name;
    EXPECT_EQ(keys.front().time, t.problem.start) << t.name;
    EXPECT_EQ(keys.back().time, t.problem.end) << t.name;
    const double mean_gap = duration / static_cast<double>(keys.size() - 1);
    for (std::size_t i = 1; i < keys.size(); ++i) EXPECT_GT(keys[i].time - keys[i - 1].time, mean_gap / 40) << t.name << " key " << i;
    for (const fit::Key& k : keys) EXPECT_TRUE(k.position->allFinite()) << t.name;
    fewest = std::min(fewest, keys.size()), most = std::max(most, keys.size());
    shortest = std::min(shortest, duration), longest = std::max(longest, duration);
  }
  EXPECT_LE(fewest, 4u);
  EXPECT_GE(most, 38u);
  EXPECT_LT(shortest, 1.0);
  EXPECT_GT(longest, 9.5);
}

// Rotation tracks' keys are rotation vectors within pi / 2 rad of the rest pose (where the rotation
// vector is a faithful chart of the orientation), as documented.
TEST(Corpus, RotationKeysStayWithinAQuarterTurn) {
  for (const Track& t : tracks(0, 40))
    for (const fit::Key& k : t.problem.keys) EXPECT_LT(k.position->norm(), M_PI / 2) << t.name;
}

// The keys lie on no single spring: the irregular gaps are irregular (not a uniform grid).
TEST(Corpus, KeyTimesAreIrregular) {
  const Track t = make_track(Kind::hand_placed, 3, false);
  const auto& keys = t.problem.keys;
  ASSERT_GE(keys.size(), 4u);
  double lo = HUGE_VAL, hi = 0;
  for (std::size_t i = 1; i < keys.size(); ++i) lo = std::min(lo, keys[i].time - keys[i - 1].time), hi = std::max(hi, keys[i].time - keys[i - 1].time);
  EXPECT_GT(hi, 1.2 * lo);
}

}  // namespace
}  // namespace pinnbake::corpus
