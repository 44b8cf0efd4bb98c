// The scale-out examples of examples/cluster: the Slurm array script run as two local shards,
// then the merge step, give the table of one unsharded run; the Kubernetes Job's dlf-batch
// flags exist.
#include "apps/tool_fixture.h"

#include <nlohmann/json.hpp>

#include <regex>

namespace dlf::tooltest {
namespace {

int RunScript(const std::string& env, const std::string& script, const std::string& log) {
  const std::string cmd =
      env + " bash " + testing::SourceDir() + "/examples/cluster/" + script + " > " + log + " 2>&1";
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(ClusterExamplesTest, SlurmShardsAndMergeGiveTheUnshardedTable) {
  const std::string dir = MakeDataset("cluster", 3);
  const std::string out = dir + "/sharded";
  const std::string env = "DLF_BIN=" + BinDir() + " SOURCE='--root " + dir + "/data' OUT=" + out +
                          " METHODS=conventional EXTRA_FLAGS='" + FastFlags(dir) +
                          "' SLURM_ARRAY_TASK_COUNT=2";
  ASSERT_EQ(RunScript(env + " SLURM_ARRAY_TASK_ID=0", "slurm-drive.sh", dir + "/shard0.log"), 0)
      << ReadText(dir + "/shard0.log");
  // Before the second shard the merge step refuses: frame 000001 is missing.
  EXPECT_EQ(RunScript(env, "merge.sh", dir + "/merge_early.log"), 1);
  EXPECT_NE(ReadText(dir + "/merge_early.log").find("000001"), std::string::npos)
      << ReadText(dir + "/merge_early.log");
  ASSERT_EQ(RunScript(env + " SLURM_ARRAY_TASK_ID=1", "slurm-drive.sh", dir + "/shard1.log"), 0)
      << ReadText(dir + "/shard1.log");
  ASSERT_EQ(RunScript(env, "merge.sh", dir + "/merge.log"), 0) << ReadText(dir + "/merge.log");
  // One unsharded run of the same frames.
  const ToolRun r =
      RunTool("dlf-batch",
              "--root " + dir + "/data --out " + dir + "/single --methods conventional " +
                  FastFlags(dir) + " --progress=false",
              dir);
  ASSERT_EQ(r.rc, 0) << r.err;
  const auto a = nlohmann::json::parse(ReadText(out + "/metrics.json"));
  const auto b = nlohmann::json::parse(ReadText(dir + "/single/metrics.json"));
  for (const char* k : {"D1", "D2", "Fl", "SF", "SF_EPE"})
    EXPECT_EQ(a["conventional"]["dense"][k], b["conventional"]["dense"][k]) << k;
  EXPECT_NE(ReadText(out + "/metrics.md").find("over 3 frames"), std::string::npos);
}

TEST(ClusterExamplesTest, KubernetesJobUsesExistingFlags) {
  const std::string yaml =
      ReadText(testing::SourceDir() + "/examples/cluster/k8s-indexed-job.yaml");
  ASSERT_FALSE(yaml.empty());
  EXPECT_NE(yaml.find("completionMode: Indexed"), std::string::npos);
  EXPECT_NE(yaml.find("--shard \"$JOB_COMPLETION_INDEX\""), std::string::npos);
  const std::string dir = testing::MakeTempDir("cluster_k8s");
  const std::string help = RunTool("dlf-batch", "--help", dir).out;
  const size_t a = yaml.find("args:"), b = yaml.find("resources:");
  ASSERT_TRUE(a != std::string::npos && b != std::string::npos && a < b);
  const std::string args = yaml.substr(a, b - a);  // the container's command line
  const std::regex flag("--([a-z_]+)");
  int n = 0;
  for (auto it = std::sregex_iterator(args.begin(), args.end(), flag); it != std::sregex_iterator();
       ++it, ++n)
    EXPECT_NE(help.find("-" + (*it)[1].str()), std::string::npos)
        << "dlf-batch has no flag --" << (*it)[1].str();
  EXPECT_GE(n, 6);
}

}  // namespace
}  // namespace dlf::tooltest
