// --help and --version of every dlf-* tool (apps/common/app_util.cc, ParseFlags).
#include "apps/tool_fixture.h"

#include <dlf/densify/densify.h>
#include <dlf/pipeline/output.h>
#include <dlf/pipeline/pipeline.h>

#include <gtest/gtest.h>

#include <filesystem>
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
        ToolFlag{"dlf-stats", "-json"}, ToolFlag{"dlf-convert-tf", "-checkpoint"},
        ToolFlag{"dlf-kitti2015-scans", "-mapping"}}) {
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

// The benchmark programs (benchmarks/, built with DLF_BUILD_BENCHMARKS) parse their flags the
// same way: gflags' own help listed glog's flags with a source path ("Flags from ...").
TEST(ToolFlagsTest, BenchmarkProgramsHelpListsTheirOwnFlags) {
  const std::string dir = dlf::testing::MakeTempDir("tool_flags_bench");
  int found = 0;
  for (const ToolFlag& t :
       {ToolFlag{"dlf-bench-densify", "-counts"}, ToolFlag{"dlf-bench-network", "-runs"},
        ToolFlag{"dlf-bench-pipeline", "-sizes"}, ToolFlag{"dlf-bench-refine", "-report"},
        ToolFlag{"dlf-bench-synth", "-frames"}, ToolFlag{"dlf-eval-tables", "-densities"}}) {
    if (!std::filesystem::exists(dlf::testing::BinDir() + "/" + t.tool)) continue;
    ++found;
    ToolRun help = RunTool(t.tool, "--help", dir);
    EXPECT_EQ(help.rc, 0) << t.tool << help.err;
    EXPECT_NE(help.out.find(t.own_flag), std::string::npos) << t.tool << ":\n" << help.out;
    EXPECT_EQ(help.out.find("Flags from"), std::string::npos) << t.tool << ":\n" << help.out;
    EXPECT_EQ(help.out.find("logtostderr"), std::string::npos) << t.tool << " lists glog's flags";
  }
  if (found == 0) GTEST_SKIP() << "no benchmark programs built (DLF_BUILD_BENCHMARKS=OFF)";
}

// The help text of one flag ("-name (...) type: T default: V"), up to the next flag.
std::string FlagHelp(const std::string& help, const std::string& name) {
  const size_t at = help.find("-" + name + " (");
  if (at == std::string::npos) return "";
  const size_t end = help.find("\n    -", at);
  return help.substr(at, end == std::string::npos ? std::string::npos : end - at);
}

// Regression (one-truth issue, item 3): the pipeline flags' defaults were literal copies of the
// library's; a changed library default (the anchor densifier) left the tools on the old one.
TEST(ToolFlagsTest, PipelineFlagDefaultsAreTheLibrarys) {
  const std::string dir = dlf::testing::MakeTempDir("tool_flags_defaults");
  const pipeline::PipelineOptions po;
  const pipeline::OutputOptions oo;
  const std::string anchor = densify::DensifyMethodName(po.anchor_densify.method);
  const std::string conv = densify::DensifyMethodName(po.conventional.densify.method);
  for (const char* tool : {"dlf-run", "dlf-batch"}) {
    const ToolRun help = RunTool(tool, "--help", dir);
    ASSERT_EQ(help.rc, 0) << help.err;
    auto has = [&](const std::string& flag, const std::string& value) {
      const std::string h = FlagHelp(help.out, flag);
      EXPECT_NE(h.find("default: " + value), std::string::npos)
          << tool << " --" << flag << ": " << h;
    };
    has("anchor_densify", "\"" + anchor + "\"");
    has("densify", "\"" + conv + "\"");
    has("levels", std::to_string(po.refinement.levels));
    has("threads", std::to_string(po.refinement.num_threads));
    has("scene_model", po.refinement.scene_model ? "true" : "false");
    has("ego_motion", po.refinement.use_ego_motion ? "true" : "false");
    has("network_lidar_scale", po.network_lidar_scale ? "true" : "false");
    has("panel", oo.write_panel ? "true" : "false");
    has("ply_stride", std::to_string(oo.ply_stride));
  }
  // The pictures' colour scales: per frame for dlf-run (the library's), fixed for dlf-batch so
  // that a drive's pictures compare (user-frictions issue, item 6).
  const ToolRun run = RunTool("dlf-run", "--help", dir),
                batch = RunTool("dlf-batch", "--help", dir);
  EXPECT_NE(FlagHelp(run.out, "picture_max_disparity").find("default: 0"), std::string::npos);
  EXPECT_NE(FlagHelp(batch.out, "picture_max_disparity").find("default: 96"), std::string::npos)
      << FlagHelp(batch.out, "picture_max_disparity");
  EXPECT_NE(FlagHelp(batch.out, "picture_max_flow").find("default: 256"), std::string::npos);
}

}  // namespace
}  // namespace dlf::tooltest
