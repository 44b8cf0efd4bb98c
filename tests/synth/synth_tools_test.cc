// End-to-end checks of the dlf-synth tool and of its data with dlf-eval: the ground truth,
// copied as an estimate, scores 0 % outliers. Both programs are looked up next to this test
// binary (build/bin); the test skips visibly when one has not been built.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "common/test_util.h"

namespace {

namespace fs = std::filesystem;

using dlf::testing::BinDir;

int RunCommand(const std::string& cmd) {
  const int rc = std::system((cmd + " > /dev/null 2>&1").c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

TEST(SynthToolsTest, GroundTruthCopiedAsEstimateScoresZeroOutliersInDlfEval) {
  const std::string dlf_synth = BinDir() + "/dlf-synth", dlf_eval = BinDir() + "/dlf-eval";
  if (!fs::exists(dlf_synth) || !fs::exists(dlf_eval))
    GTEST_SKIP() << "SKIPPED: dlf-synth or dlf-eval not built in " << BinDir();
  const std::string dir = dlf::testing::MakeTempDir("synth_eval");
  const std::string gt = dir + "/gt", est = dir + "/est";
  ASSERT_EQ(
      RunCommand(dlf_synth + " --out " + gt +
                 " --split test --count 2 --width 320 --height 96 --lidar_points 300 --quiet"),
      0);
  fs::create_directories(est);
  for (auto [from, to] :
       {std::pair{"flow_occ", "flow"}, {"disp_occ_0", "disp_0"}, {"disp_occ_1", "disp_1"}})
    fs::copy(gt + "/" + from, est + "/" + to, fs::copy_options::recursive);
  ASSERT_EQ(
      RunCommand(dlf_eval + " --gt " + gt + " --est " + est + " --json " + dir + "/m.json --quiet"),
      0);
  std::ifstream in(dir + "/m.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j.at("num_frames").get<int>(), 2);
  for (const char* m : {"D1", "D2", "Fl", "SF"}) EXPECT_EQ(j.at(m).get<double>(), 0.0) << m;
  for (const char* set : {"occ", "noc"})
    for (const char* m : {"D1", "D2", "Fl", "SF"}) {
      EXPECT_EQ(j.at(set).at(m).at("all").at("outliers").get<int64_t>(), 0) << set << " " << m;
      EXPECT_GT(j.at(set).at(m).at("all").at("pixels").get<int64_t>(), 320 * 96) << set << " " << m;
    }
}

TEST(SynthToolsTest, DlfSynthRejectsBadArguments) {
  const std::string dlf_synth = BinDir() + "/dlf-synth";
  if (!fs::exists(dlf_synth)) GTEST_SKIP() << "SKIPPED: " << dlf_synth << " not built";
  const std::string dir = dlf::testing::MakeTempDir("synth_cli");
  EXPECT_EQ(RunCommand(dlf_synth + " --out " + dir + "/a --split bogus"), 1);
  EXPECT_EQ(RunCommand(dlf_synth + " --split test"), 1);  // no --out
  EXPECT_EQ(RunCommand(dlf_synth + " --out " + dir + "/b --lidar_points 10"), 1);
  EXPECT_EQ(RunCommand(dlf_synth + " --out " + dir + "/c --lidar_pattern spiral"), 1);
  EXPECT_FALSE(fs::exists(dir + "/a"));
  EXPECT_FALSE(fs::exists(dir + "/b"));
}

}  // namespace
