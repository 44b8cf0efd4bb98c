// dlf-kitti2015-scans: the velodyne scans of both times of KITTI 2015 scene-flow frames, taken
// from the KITTI raw drives, laid out as the dataset root's velodyne/<id>_10.bin, _11.bin.
//
//   dlf-kitti2015-scans --root KITTI2015/training --mapping devkit/mapping/train_mapping.txt
//                       --raw RAW_DIR [--frames ID,ID] [--max_image_difference 2]
//
// --mapping: the scene-flow devkit's train_mapping.txt; line i (0-based) belongs to frame
//   i (000000, 000001, ...) and reads "DATE DRIVE_sync RAWFRAME" (RAWFRAME: the raw frame of
//   image _10), or is empty for a frame without raw data (skipped, counted).
// --raw: the folder holding the raw drives as downloaded and unpacked (DATE/DRIVE_sync/
//   image_02/data/NNNNNNNNNN.png, velodyne_points/data/NNNNNNNNNN.bin).
// For each frame the raw images RAWFRAME and RAWFRAME + 1 must be the root's image_2/<id>_10.png
// and _11.png (mean absolute difference at most --max_image_difference grey levels, same
// size): that checks the mapping line and the one-frame offset of _11 before a scan is copied.
// A frame that fails the check is reported with the difference and nothing is written for it;
// the tool then exits 1. Existing velodyne files are replaced atomically.
#include <dlf/core/file_util.h>

#include <gflags/gflags.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "common/app_util.h"

DEFINE_string(root, "", "KITTI 2015 scene-flow training folder (image_2/ ...); velodyne/ is written");
DEFINE_string(mapping, "", "the scene-flow devkit's mapping/train_mapping.txt");
DEFINE_string(raw, "", "folder of the KITTI raw drives (DATE/DRIVE_sync/...)");
DEFINE_string(frames, "", "comma-separated frame ids (default: every mapped frame)");
DEFINE_double(max_image_difference, 2.0,
              "largest mean absolute grey-level difference between a raw image and the root's");

namespace {

constexpr const char* kTool = "dlf-kitti2015-scans";
namespace fs = std::filesystem;
using dlf::apps::Fail;

struct MappedFrame {
  std::string id, date, drive;
  long long raw_frame = -1;
};

std::string Padded(long long n, int width) {
  std::string s = std::to_string(n);
  return std::string(width > static_cast<int>(s.size()) ? width - s.size() : 0, '0') + s;
}

// The mapped frames of the file; errors name the line.
dlf::Result<std::vector<MappedFrame>> ReadMapping(const std::string& path, int* unmapped) {
  std::ifstream in(path);
  if (!in) return dlf::Status::Error(path + ": cannot open the mapping file");
  std::vector<MappedFrame> out;
  std::string line;
  *unmapped = 0;
  for (int i = 0; std::getline(in, line); ++i) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ss(line);
    MappedFrame f;
    f.id = Padded(i, 6);
    std::string frame, extra;
    if (!(ss >> f.date)) {
      ++*unmapped;
      continue;
    }
    if (!(ss >> f.drive >> frame) || (ss >> extra) ||
        frame.find_first_not_of("0123456789") != std::string::npos || frame.size() > 10)
      return dlf::Status::Error(path + ": line " + std::to_string(i + 1) + " ('" + line +
                                "') is not 'DATE DRIVE_sync RAWFRAME'");
    f.raw_frame = std::stoll(frame);
    out.push_back(f);
  }
  if (out.empty()) return dlf::Status::Error(path + ": no mapped frame in the file");
  return out;
}

// Mean absolute difference of two images read as grey (-1 when either is missing or sizes
// differ).
double ImageDifference(const std::string& a, const std::string& b) {
  const cv::Mat x = cv::imread(a, cv::IMREAD_GRAYSCALE), y = cv::imread(b, cv::IMREAD_GRAYSCALE);
  if (x.empty() || y.empty() || x.size() != y.size()) return -1;
  cv::Mat d;
  cv::absdiff(x, y, d);
  return cv::mean(d)[0];
}

// Copies both scans of frame `f` after checking its images; an error names the frame.
dlf::Status LayOut(const MappedFrame& f) {
  const std::string drive = FLAGS_raw + "/" + f.date + "/" + f.drive;
  std::string scans[2];
  for (int t = 0; t < 2; ++t) {
    const std::string n = Padded(f.raw_frame + t, 10);
    const std::string raw_image = drive + "/image_02/data/" + n + ".png";
    const std::string image = FLAGS_root + "/image_2/" + f.id + (t == 0 ? "_10" : "_11") + ".png";
    scans[t] = drive + "/velodyne_points/data/" + n + ".bin";
    if (!fs::is_regular_file(raw_image) || !fs::is_regular_file(scans[t]))
      return dlf::Status::Error("frame " + f.id + ": " +
                                (fs::is_regular_file(raw_image) ? scans[t] : raw_image) +
                                " does not exist (is the drive downloaded under --raw?)");
    const double diff = ImageDifference(raw_image, image);
    if (diff < 0)
      return dlf::Status::Error("frame " + f.id + ": " + image + " is missing or its size differs from " +
                                raw_image);
    if (diff > FLAGS_max_image_difference) {
      char msg[64];
      std::snprintf(msg, sizeof msg, "%.2f", diff);
      return dlf::Status::Error("frame " + f.id + ": " + raw_image + " differs from " + image +
                                " by " + msg + " grey levels on average (more than " +
                                std::to_string(FLAGS_max_image_difference) +
                                "): the mapping line does not match this frame");
    }
  }
  for (int t = 0; t < 2; ++t) {
    std::vector<unsigned char> bytes;
    DLF_RETURN_IF_ERROR(dlf::ReadFileBytes(scans[t], &bytes));
    if (bytes.empty() || bytes.size() % 16 != 0)
      return dlf::Status::Error(scans[t] + ": not a velodyne scan (size " +
                                std::to_string(bytes.size()) + " is not a multiple of 16 bytes)");
    DLF_RETURN_IF_ERROR(dlf::WriteFileAtomically(
        FLAGS_root + "/velodyne/" + f.id + (t == 0 ? "_10" : "_11") + ".bin", bytes));
  }
  return dlf::Status::Ok();
}

int Run() {
  if (FLAGS_root.empty() || FLAGS_mapping.empty() || FLAGS_raw.empty())
    Fail(kTool, "--root, --mapping and --raw are required");
  if (!fs::is_directory(FLAGS_root + "/image_2"))
    Fail(kTool, FLAGS_root + ": no image_2/ folder (give the KITTI 2015 training folder)");
  int unmapped = 0;
  auto mapping = ReadMapping(FLAGS_mapping, &unmapped);
  if (!mapping.ok()) Fail(kTool, mapping.message());
  const std::vector<std::string> wanted = dlf::apps::SplitCommaList(FLAGS_frames);
  std::set<std::string> left(wanted.begin(), wanted.end());
  std::error_code ec;
  fs::create_directories(FLAGS_root + "/velodyne", ec);
  if (ec) Fail(kTool, FLAGS_root + "/velodyne: cannot create the folder (" + ec.message() + ")");
  int done = 0, failed = 0;
  for (const MappedFrame& f : *mapping) {
    if (!wanted.empty() && !left.erase(f.id)) continue;
    const dlf::Status s = LayOut(f);
    if (s.ok()) {
      ++done;
      std::printf("%s: %s %s %s -> velodyne/%s_10.bin, _11.bin\n", kTool, f.id.c_str(),
                  f.date.c_str(), f.drive.c_str(), f.id.c_str());
    } else {
      ++failed;
      std::fprintf(stderr, "%s: error: %s\n", kTool, s.message().c_str());
    }
  }
  for (const std::string& id : left)
    std::fprintf(stderr, "%s: warning: frame %s has no mapping line with raw data\n", kTool,
                 id.c_str());
  std::printf("%s: %d frame(s) laid out, %d failed, %d line(s) without raw data in %s\n", kTool,
              done, failed, unmapped, FLAGS_mapping.c_str());
  return failed > 0 || !left.empty() ? 1 : 0;
}

}  // namespace

int ToolMain(int argc, char** argv) {
  dlf::apps::ParseFlags(kTool,
                        "dlf-kitti2015-scans --root KITTI2015/training --mapping "
                        "train_mapping.txt --raw RAW_DIR [--frames ID,ID]",
                        &argc, &argv);
  if (argc > 1) Fail(kTool, std::string("unexpected argument '") + argv[1] + "'");
  return Run();
}

int main(int argc, char** argv) { return dlf::apps::GuardedMain(kTool, argc, argv, ToolMain); }
