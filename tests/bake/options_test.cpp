#include "bake/options.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <set>
#include <sstream>

#include "core/error.h"
#include "test_util.h"

namespace pinnbake::bake {
namespace {

using nlohmann::json;

std::string error_of(const std::function<void()>& f, Exit code = Exit::usage) { return test::error_message(f, code); }

TEST(Options, NamesAreUniqueAndFindable) {
  std::set<std::string> names;
  for (const SettingSpec& s : setting_specs()) {
    EXPECT_TRUE(names.insert(s.name).second) << s.name;
    EXPECT_EQ(find_setting(s.name), &s);
    EXPECT_FALSE(s.help.empty()) << s.name;
  }
  EXPECT_EQ(find_setting("no-such"), nullptr);
  // The names scripts outside the project call must exist.
  for (const char* fixed : {"method", "keys", "fps", "output", "tolerance", "seed", "key-tolerance"})
    EXPECT_TRUE(names.count(fixed)) << fixed;
}

TEST(Options, DefaultsAreTheBuiltInOnes) {
  const json d = settings_json(NodeSettings{});
  EXPECT_EQ(d["method"], "spring");
  EXPECT_EQ(d["keys"], "exact");
  EXPECT_EQ(d["output"], "linear");
  EXPECT_EQ(d["fps"], "60");
  EXPECT_EQ(d["collocation"], "100");   // thesis: 100 collocation points
  EXPECT_EQ(d["w-momentum"], "0.001");  // thesis section 4.1.1
  EXPECT_EQ(d["w-keys"], "0.1");
  EXPECT_EQ(d["w-energy"], "0");
  EXPECT_EQ(d["width"], "16");
  EXPECT_EQ(d["hidden-layers"], "5");
  EXPECT_EQ(d["anchor"], "parent");
  EXPECT_EQ(d["stiffness"], "auto");
}

TEST(Options, CliValuesBecomeJson) {
  EXPECT_EQ(cli_value("30"), json(30.0));
  EXPECT_EQ(cli_value("on"), json(true));
  EXPECT_EQ(cli_value("false"), json(false));
  EXPECT_EQ(cli_value("0,-9.81,0"), json({0.0, -9.81, 0.0}));
  EXPECT_EQ(cli_value("soft"), json("soft"));
  EXPECT_EQ(cli_value("node:Arm.L"), json("node:Arm.L"));
  EXPECT_EQ(cli_value("1,x,2"), json("1,x,2"));  // left for the setter to reject
}

TEST(Options, AppliesEveryKindOfValue) {
  NodeSettings s;
  apply_setting(s, "fps", 24, "--fps");
  apply_setting(s, "keys", "soft", "--keys");
  apply_setting(s, "gravity", json({0.0, -9.81, 0.0}), "--gravity");
  apply_setting(s, "stiffness", 250, "--stiffness");
  apply_setting(s, "learn-stiffness", false, "--learn-stiffness");
  apply_setting(s, "anchor", json({1.0, 2.0, 3.0}), "--anchor");
  EXPECT_EQ(s.fps, 24);
  EXPECT_EQ(s.fit.keys, fit::KeyMode::soft);
  EXPECT_EQ(s.fit.gravity[1], -9.81);
  ASSERT_TRUE(s.fit.stiffness);
  EXPECT_EQ(*s.fit.stiffness, 250);
  EXPECT_FALSE(s.fit.learn_stiffness);
  EXPECT_EQ(s.fit.anchor_mode, fit::AnchorMode::point);
  EXPECT_EQ(s.fit.anchor[2], 3);
  apply_setting(s, "anchor", "node:Root", "x");
  EXPECT_EQ(s.anchor_node, "Root");
  EXPECT_EQ(s.fit.anchor_mode, fit::AnchorMode::point);
  apply_setting(s, "anchor", "learned", "x");
  EXPECT_TRUE(s.anchor_node.empty());
  EXPECT_EQ(s.fit.anchor_mode, fit::AnchorMode::learned);
  apply_setting(s, "stiffness", "auto", "x");
  EXPECT_FALSE(s.fit.stiffness);
  // --rotation-anchor: rest, learned (from the rest rotation) or a quaternion; each replaces the others.
  apply_setting(s, "rotation-anchor", "learned", "x");
  EXPECT_TRUE(s.fit.torsion.learn_anchor);
  EXPECT_FALSE(s.fit.torsion.anchor);
  EXPECT_EQ(settings_json(s)["rotation-anchor"], "learned");
  apply_setting(s, "rotation-anchor", json({0.0, 0.0, 0.6, 0.8}), "x");
  EXPECT_FALSE(s.fit.torsion.learn_anchor);
  ASSERT_TRUE(s.fit.torsion.anchor);
  EXPECT_EQ((*s.fit.torsion.anchor)[2], 0.6);
  apply_setting(s, "rotation-anchor", "rest", "x");
  EXPECT_FALSE(s.fit.torsion.learn_anchor);
  EXPECT_FALSE(s.fit.torsion.anchor);
  // The rope's network is its own; the spring's shape does not change it.
  apply_setting(s, "width", 40, "--width");
  apply_setting(s, "rope-width", 9, "--rope-width");
  apply_setting(s, "rope-hidden-layers", 2, "--rope-hidden-layers");
  EXPECT_EQ(s.fit.network.width, 40);
  EXPECT_EQ(s.rope.network.width, 9);
  EXPECT_EQ(s.rope.network.hidden_layers, 2);
}

TEST(Options, ShownValuesParseBackToTheSameSettings) {
  NodeSettings s;
  apply_setting(s, "gravity", json({0.5, -9.81, 0.25}), "t");
  apply_setting(s, "anchor", json({1.0, 2.0, 3.0}), "t");
  apply_setting(s, "damping", 0.125, "t");
  apply_setting(s, "rotation-anchor", "learned", "t");
  const json shown = settings_json(s);
  NodeSettings back;
  for (const auto& [key, text] : shown.items()) apply_setting(back, key, cli_value(text.get<std::string>()), "t");
  EXPECT_EQ(settings_json(back), shown);
}

TEST(Options, BadValuesNameTheKeyAndTheSource) {
  NodeSettings s;
  EXPECT_EQ(error_of([&] { apply_setting(s, "fps", 0, "--fps"); }), "--fps: 0 is out of range (0, 1000]");
  EXPECT_EQ(error_of([&] { apply_setting(s, "fps", "abc", "--fps"); }), "--fps: expected a number, got \"abc\"");
  EXPECT_EQ(error_of([&] { apply_setting(s, "keys", "maybe", "cfg.json: defaults"); }),
            "cfg.json: defaults: keys: expected exact|soft, got \"maybe\"");
  EXPECT_EQ(error_of([&] { apply_setting(s, "colour", 1, "x.gltf: nodes[2].extras.pinnbake"); }),
            "x.gltf: nodes[2].extras.pinnbake: unknown setting 'colour'");
  EXPECT_NE(error_of([&] { apply_setting(s, "collocation", 2.5, "c"); }).find("expected an integer"), std::string::npos);
  EXPECT_NE(error_of([&] { apply_setting(s, "seed", 1.5, "c"); }).find("expected an integer"), std::string::npos);
  EXPECT_NE(error_of([&] { apply_setting(s, "gravity", json({1, 2}), "c"); }).find("expected X,Y,Z"), std::string::npos);
  EXPECT_NE(error_of([&] { apply_setting(s, "damping", -1, "c"); }).find("out of range"), std::string::npos);
  EXPECT_NE(error_of([&] { apply_setting(s, "mass", 0, "c"); }).find("out of range"), std::string::npos);
  EXPECT_NE(error_of([&] { apply_setting(s, "learn-damping", "sometimes", "c"); }).find("on/off"), std::string::npos);
  EXPECT_NE(error_of([&] { apply_setting(s, "anchor", "node:", "c"); }).find("node:NAME"), std::string::npos);
  EXPECT_NE(error_of([&] { apply_setting(s, "tolerance", std::nan(""), "c"); }).find("out of range"), std::string::npos);
}

TEST(Range, TextReadsAsWritten) {
  EXPECT_EQ((Range{0, 1e12, true}.text()), "(0, 1e12]");
  EXPECT_EQ((Range{-1e12, 1e12}.text()), "[-1e12, 1e12]");
  EXPECT_EQ((Range{0, 1e6}.text()), "[0, 1e6]");
  EXPECT_EQ((Range{0, 9007199254740992.0}.text()), "[0, 2^53]");
  EXPECT_EQ((Range{1, 1024}.text()), "[1, 1024]");
  EXPECT_EQ((Range{0, 1000, true}.text()), "(0, 1000]");
  EXPECT_EQ((Range{0.5, 2.5}.text()), "[0.5, 2.5]");
}

TEST(Range, ContainsHonoursOpenAndClosedBounds) {
  const Range open{0, 1, true}, closed{0, 1};
  EXPECT_FALSE(open.contains(0));
  EXPECT_TRUE(closed.contains(0));
  EXPECT_TRUE(open.contains(1));
  EXPECT_FALSE(closed.contains(1.0000001));
  EXPECT_FALSE(closed.contains(std::nan("")));
  EXPECT_FALSE(closed.contains(-INFINITY));
}

// The table said (0, 1e12] and the error (0, 1000000000000]. Both now print the spec's Range.
TEST(Options, ErrorAndTableShowTheSameRange) {
  const std::string md = settings_markdown();
  for (const SettingSpec& spec : setting_specs()) {
    if (!spec.range) continue;
    SCOPED_TRACE(spec.name);
    const double outside = spec.range->hi * 2 + 1;
    const json value = spec.value.find("X,Y,Z") != std::string::npos ? json({0.0, outside, 0.0}) : json(outside);
    NodeSettings s;
    EXPECT_NE(error_of([&] { apply_setting(s, spec.name, value, "--" + spec.name); }).find(" is out of range " + spec.range->text()),
              std::string::npos);
    EXPECT_NE(md.find("| `--" + spec.name + "` | `"), std::string::npos);
    EXPECT_NE(md.find("` | " + spec.range->text() + " | " + spec.help.substr(0, 10)), std::string::npos);
  }
}

TEST(Options, EverySettingHasAHelpGroup) {
  for (const SettingSpec& s : setting_specs())
    EXPECT_NE(std::find(kSettingGroups.begin(), kSettingGroups.end(), s.group), kSettingGroups.end()) << s.name;
}

TEST(Options, CombinationsAreChecked) {
  NodeSettings s;
  s.fit.w_momentum = 0;
  EXPECT_NE(error_of([&] { check_settings(s, "n"); }).find("cannot both be 0"), std::string::npos);
  NodeSettings soft;
  soft.fit.keys = fit::KeyMode::soft;
  soft.fit.w_keys = 0;
  EXPECT_NE(error_of([&] { check_settings(soft, "n"); }).find("w-keys"), std::string::npos);
  // The inextensible limit has no wave speed to learn: a usage error on a rope node, its name in the message.
  NodeSettings rope;
  rope.method = Method::rope;
  apply_setting(rope, "wave-speed", "inextensible", "--wave-speed");
  apply_setting(rope, "rope-learn-wave-speed", true, "--rope-learn-wave-speed");
  const std::string e = error_of([&] { check_settings(rope, "RopeTop"); });
  EXPECT_NE(e.find("RopeTop: rope settings: the inextensible limit has no wave speed to learn"), std::string::npos) << e;
  apply_setting(rope, "rope-learn-wave-speed", false, "--rope-learn-wave-speed");
  apply_setting(rope, "rope-learn-damping", true, "--rope-learn-damping");
  check_settings(rope, "RopeTop");
  // The continuous rope model takes exact keys only: soft keys with it are a usage error naming the node.
  apply_setting(rope, "rope-model", "continuous", "--rope-model");
  EXPECT_EQ(rope.rope.model, fit::RopeModel::continuous);
  apply_setting(rope, "keys", "soft", "--keys");
  const std::string soft_rope = error_of([&] { check_settings(rope, "RopeTop"); });
  EXPECT_NE(soft_rope.find("RopeTop: rope settings: the continuous rope model takes exact keys only"), std::string::npos) << soft_rope;
  EXPECT_THROW(apply_setting(rope, "rope-model", "lumped", "--rope-model"), Error);
  check_settings(NodeSettings{}, "n");
}

TEST(Options, ShardsParse) {
  EXPECT_EQ(parse_shard("0/1").index, 0);
  EXPECT_EQ(parse_shard("2/3").index, 2);
  EXPECT_EQ(parse_shard("2/3").count, 3);
  for (const char* bad : {"3/2", "-1/2", "1", "a/b", "1/0", "0.5/2", "1/", "/2"})
    EXPECT_NE(error_of([&] { parse_shard(bad); }).find("--shard"), std::string::npos) << bad;
}

TEST(Options, MarkdownTableListsEverySettingWithItsDefault) {
  const std::string md = settings_markdown();
  for (const SettingSpec& s : setting_specs()) EXPECT_NE(md.find("| `--" + s.name + "` |"), std::string::npos) << s.name;
  EXPECT_NE(md.find("| `--fps` | `N` | `60` | (0, 1000] |"), std::string::npos);
}

TEST(Options, LimitsParseTheirRangeAndAreTabled) {
  CostLimits c;
  const auto set = [&](const std::string& name, const std::string& text) {
    for (const LimitSpec& l : limit_specs())
      if (l.name == name) return l.set(c, text);
    ADD_FAILURE() << "no limit " << name;
  };
  set("max-samples", "1000");
  EXPECT_EQ(c.max_samples, 1000);
  set("fit-seconds", "0.5");
  EXPECT_EQ(c.fit_seconds, 0.5);
  set("max-width", "256");
  EXPECT_EQ(c.max_width, 256);
  EXPECT_EQ(error_of([&] { set("max-width", "257"); }), "--max-width: expected an integer in [1, 256], got '257'");
  EXPECT_EQ(error_of([&] { set("max-samples", "1.5"); }), "--max-samples: expected an integer in [1, 1e12], got '1.5'");
  EXPECT_EQ(error_of([&] { set("fit-seconds", "0"); }), "--fit-seconds: expected a number in (0, 1e6], got '0'");
  EXPECT_NE(error_of([&] { set("max-iterations", "lots"); }).find("--max-iterations"), std::string::npos);
  // The fit budget's default is the fit layer's.
  EXPECT_EQ(CostLimits{}.fit_seconds, fit::FitSettings{}.max_seconds);
  const std::string md = limits_markdown();
  // Say once: the table row, the help's range and the error all show the limit's one Range; its bounds pass.
  for (const LimitSpec& l : limit_specs()) {
    EXPECT_NE(md.find("| `--" + l.name + "` | `" + l.value + "` | `" + l.show(CostLimits{}) + "` | " + l.range.text() + " |"),
              std::string::npos)
        << l.name;
    EXPECT_NE(error_of([&] { l.set(c, "1e300"); }).find(" in " + l.range.text() + ", got '1e300'"), std::string::npos) << l.name;
    std::ostringstream hi;
    hi.precision(17);
    hi << l.range.hi;
    EXPECT_NO_THROW(l.set(c, hi.str())) << l.name;
  }
  EXPECT_NE(md.find("| `--max-samples` | `N` | `1000000` | [1, 1e12] |"), std::string::npos) << md;
  EXPECT_NE(md.find("| JSON depth | | `256` | fixed |"), std::string::npos) << md;
}

}  // namespace
}  // namespace pinnbake::bake
