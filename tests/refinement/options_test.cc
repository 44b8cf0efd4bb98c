// RefinementOptions by name (refinement/src/options.cc): every field is reachable, values
// round-trip, and bad names or values name the problem.
#include <dlf/refinement/refinement.h>

#include <gtest/gtest.h>

#include <set>
#include <string>

namespace dlf::refinement {
namespace {

TEST(RefinementOptionsByNameTest, EveryFieldRoundTripsThroughItsName) {
  const RefinementOptions defaults;
  std::set<std::string> names;
  for (const RefinementField& f : RefinementFields()) {
    EXPECT_TRUE(names.insert(f.name).second) << f.name << " listed twice";
    RefinementOptions o;
    // A value other than the default, of the field's type.
    const std::string before = RefinementFieldValue(o, f);
    const std::string value = before == "true" ? "false" : before == "false" ? "true" : "3";
    ASSERT_TRUE(SetRefinementOption(f.name, value, &o).ok()) << f.name;
    EXPECT_EQ(RefinementFieldValue(o, f), value) << f.name;
    // Only that field changed.
    for (const RefinementField& g : RefinementFields()) {
      if (std::string(g.name) == f.name) continue;
      EXPECT_EQ(RefinementFieldValue(o, g), RefinementFieldValue(defaults, g))
          << "setting " << f.name << " changed " << g.name;
    }
  }
  // The scalar fields a user tunes most are there (the list is kept by hand).
  for (const char* n : {"border_rigid_px", "free_to_static", "static_prior_logodds", "levels",
                        "anchor_d0_weight", "flow_selection_rigid_disparity_px", "num_threads"})
    EXPECT_TRUE(names.count(n)) << n;
  EXPECT_GE(names.size(), 50u);
}

TEST(RefinementOptionsByNameTest, ListsApplyInOrderAndAreValidated) {
  RefinementOptions o;
  ASSERT_TRUE(SetRefinementOptions("border_rigid_px=12.5,scene_model=false,levels=2", &o).ok());
  EXPECT_EQ(o.border_rigid_px, 12.5);
  EXPECT_FALSE(o.scene_model);
  EXPECT_EQ(o.levels, 2);
  EXPECT_TRUE(SetRefinementOptions("", &o).ok());
  struct Case {
    std::string list, expect;
  };
  for (const Case& c : {Case{"bogus=1", "unknown refinement option 'bogus'"},
                        Case{"levels=two", "'two' is not an integer"},
                        Case{"levels=2.5", "not an integer"},
                        Case{"scene_model=yes", "true or false"},
                        Case{"border_rigid_px=nan", "finite number"},
                        Case{"border_rigid_px", "NAME=VALUE"},
                        Case{"levels=0", "levels must be in [1, 8]"},
                        Case{"border_rigid_px=-1", "border_rigid_px"}}) {
    RefinementOptions p;
    const Status s = SetRefinementOptions(c.list, &p);
    ASSERT_FALSE(s.ok()) << c.list;
    EXPECT_NE(s.message().find(c.expect), std::string::npos) << s.message();
  }
}

}  // namespace
}  // namespace dlf::refinement
