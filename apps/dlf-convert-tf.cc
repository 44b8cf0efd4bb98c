// dlf-convert-tf: lists a TensorFlow checkpoint (tensor bundle) or converts the authors'
// DeepLiDARFlow checkpoint into the project's safetensors weights, without TensorFlow.
//
//   dlf-convert-tf --list PREFIX
//       one line per tensor: name, dtype, shape and, for DT_FLOAT tensors of at most 8
//       values, the values (tab-separated); a summary goes to stderr.
//   dlf-convert-tf --checkpoint model/DeepLiDARFlow-KITTI --out kitti.safetensors [--dataset KITTI]
//       (--dataset defaults to the dataset the checkpoint's name names; required otherwise)
//       converts (see dlf/network/tf_convert.h); nothing is written on any error.
#include <dlf/network/tf_bundle.h>
#include <dlf/network/tf_convert.h>

#include <gflags/gflags.h>

#include <cstdio>
#include <string>

#include "common/app_util.h"

DEFINE_string(list, "", "Checkpoint prefix to list (reads PREFIX.index and PREFIX.data-*)");
DEFINE_string(checkpoint, "", "Checkpoint prefix to convert, e.g. model/DeepLiDARFlow-KITTI");
DEFINE_string(out, "", "Output safetensors path for --checkpoint");
DEFINE_string(dataset, "",
              "Preprocessing constants written to the metadata: KITTI or FT3D (what the checkpoint "
              "was trained on). Default: the dataset the checkpoint's file name names "
              "(DeepLiDARFlow-KITTI, DeepLiDARFlow-FT3D); required when it names none");
DEFINE_bool(allow_unexpected, false,
            "Convert even when the checkpoint holds keys that are neither model variables nor "
            "optimiser/bookkeeping keys (they are listed and skipped)");
DEFINE_string(note, "", "Free text appended to the dlf.provenance metadata");

namespace {

constexpr const char* kTool = "dlf-convert-tf";

std::string ShapeText(const std::vector<int64_t>& s) {
  std::string out = "[";
  for (size_t i = 0; i < s.size(); ++i) {
    if (i) out += ',';
    out += std::to_string(s[i]);
  }
  return out + "]";
}

int List(const std::string& prefix) {
  auto bundle = dlf::network::TfBundle::Open(prefix);
  if (!bundle.ok()) dlf::apps::Fail(kTool, bundle.message());
  int failures = 0;
  for (const auto& t : bundle->tensors()) {
    std::string line =
        t.name + "\t" + dlf::network::TfDataTypeName(t.dtype) + "\t" + ShapeText(t.shape);
    if (t.dtype == static_cast<int>(dlf::network::TfDataType::kFloat) && t.NumElements() <= 8) {
      auto values = bundle->ReadFloat(t.name);
      if (!values.ok()) {
        line += "\tERROR: " + values.message();
        ++failures;
      } else {
        line += "\t";
        for (size_t i = 0; i < values->size(); ++i) {
          char buf[32];
          std::snprintf(buf, sizeof(buf), "%s%.9g", i ? " " : "", (*values)[i]);
          line += buf;
        }
      }
    }
    std::printf("%s\n", line.c_str());
  }
  const auto& s = bundle->index_stats();
  std::fprintf(
      stderr,
      "%s: %zu tensors, %d shard(s), index: %d data block(s), %d Snappy / %d uncompressed blocks\n",
      prefix.c_str(), bundle->tensors().size(), bundle->num_shards(), s.num_data_blocks,
      s.num_snappy_blocks, s.num_uncompressed_blocks);
  if (failures > 0) {
    std::fprintf(stderr, "%s: error: %d tensor(s) could not be read\n", kTool, failures);
    return 1;
  }
  return 0;
}

int Convert() {
  if (FLAGS_out.empty()) dlf::apps::Fail(kTool, "--checkpoint needs --out FILE.safetensors");
  dlf::network::TfConvertOptions options;
  options.dataset = FLAGS_dataset.empty() ? dlf::network::DatasetNamedBy(FLAGS_checkpoint)
                                          : FLAGS_dataset;
  if (options.dataset.empty())
    dlf::apps::Fail(kTool, FLAGS_checkpoint +
                               ": the file name names neither KITTI nor FT3D: give --dataset "
                               "KITTI or --dataset FT3D (the preprocessing it was trained with)");
  std::printf("%s: preprocessing constants of %s%s\n", kTool, options.dataset.c_str(),
              FLAGS_dataset.empty() ? " (from the checkpoint's name)" : "");
  options.allow_unexpected = FLAGS_allow_unexpected;
  options.provenance_note = FLAGS_note;
  dlf::network::TfConvertReport report;
  const dlf::Status st =
      dlf::network::ConvertTfCheckpoint(FLAGS_checkpoint, FLAGS_out, options, &report);
  if (!st.ok()) dlf::apps::Fail(kTool, st.message());
  std::printf("%s: wrote %d tensors to %s\n", kTool, report.num_converted, FLAGS_out.c_str());
  std::printf("  frame-(t+1) confidence-convolution bias naming in the checkpoint: %s\n",
              dlf::network::TfT1BiasNamingName(report.t1_bias_naming).c_str());
  std::printf("  ignored %zu optimiser/bookkeeping keys\n", report.ignored.size());
  for (const auto& u : report.unexpected) std::printf("  skipped unexpected key: %s\n", u.c_str());
  return 0;
}

}  // namespace

static int ToolMain(int argc, char** argv) {
  dlf::apps::ParseFlags(
      "dlf-convert-tf",
      "List or convert a TensorFlow checkpoint.\n"
      "  dlf-convert-tf --list PREFIX\n"
      "  dlf-convert-tf --checkpoint PREFIX --out FILE.safetensors [--dataset KITTI|FT3D]",
      &argc, &argv);
  if (argc > 1) dlf::apps::Fail(kTool, std::string("unexpected argument '") + argv[1] + "'");
  if (!FLAGS_list.empty() && !FLAGS_checkpoint.empty())
    dlf::apps::Fail(kTool, "give either --list or --checkpoint");
  if (!FLAGS_list.empty()) return List(FLAGS_list);
  if (!FLAGS_checkpoint.empty()) return Convert();
  dlf::apps::Fail(kTool, "nothing to do: give --list PREFIX or --checkpoint PREFIX --out FILE");
}

int main(int argc, char** argv) { return dlf::apps::GuardedMain(kTool, argc, argv, ToolMain); }
