// --help and --version of every dlf-* tool (apps/common/app_util.cc, ParseFlags).
#include "apps/tool_fixture.h"

#include <gtest/gtest.h>

#include <string>

namespace dlf::tooltest {
namespace {

struct ToolFlag {
  const char* tool;
  const char* own_flag;  // a flag the tool defines itself
};

TEST(ToolFlagsTest, HelpListsTheToolsOwnFlagsAndVersionPrintsTheVersion) {
  const std::string dir = dlf::testing::MakeTempDir("tool_flags");
  for (const ToolFlag& t :
       {ToolFlag{"dlf-run", "-root"}, ToolFlag{"dlf-batch", "-num_shards"},
        ToolFlag{"dlf-synth", "-lidar_pattern"}, ToolFlag{"dlf-eval", "-interpolate_background"},
        ToolFlag{"dlf-infer", "-weights"}, ToolFlag{"dlf-refine", "-init"},
        ToolFlag{"dlf-densify", "-conventional"}, ToolFlag{"dlf-project", "-velodyne"},
        ToolFlag{"dlf-stats", "-json"}, ToolFlag{"dlf-convert-tf", "-checkpoint"}}) {
    ToolRun help = RunTool(t.tool, "--help", dir);
    EXPECT_EQ(help.rc, 0) << t.tool << help.err;
    EXPECT_NE(help.out.find(t.own_flag), std::string::npos) << t.tool << ":\n" << help.out;
    EXPECT_EQ(help.out.find("logtostderr"), std::string::npos) << t.tool << " lists glog's flags";
    EXPECT_EQ(help.out.find("flagfile"), std::string::npos) << t.tool << " lists gflags' own flags";
    ToolRun version = RunTool(t.tool, "--version", dir);
    EXPECT_EQ(version.rc, 0) << t.tool;
    EXPECT_NE(version.out.find(std::string(t.tool) + " version "), std::string::npos)
        << t.tool << ": " << version.out;
  }
}

}  // namespace
}  // namespace dlf::tooltest
