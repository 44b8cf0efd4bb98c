// File helpers shared by every reader and writer: existence tests, atomic writes, whole-file reads.
#pragma once

#include <dlf/core/status.h>

#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace dlf {

/// True when `path` is a regular file (following links); false for "" and on any error.
bool IsFile(const std::string& path);
/// True when `path` is a folder (following links); false on any error.
bool IsDir(const std::string& path);

/// Reads a whole file into `bytes`. Errors name the path.
Status ReadFileBytes(const std::string& path, std::vector<unsigned char>* bytes);

/// Writes `bytes` to `path` atomically: the data goes to a temporary file in the same
/// folder, is flushed, then renamed over `path`. On any failure `path` is untouched and
/// the temporary file is removed.
Status WriteFileAtomically(const std::string& path, const void* data, size_t size);
inline Status WriteFileAtomically(const std::string& path, const std::vector<unsigned char>& b) {
  return WriteFileAtomically(path, b.data(), b.size());
}
inline Status WriteFileAtomically(const std::string& path, const std::string& s) {
  return WriteFileAtomically(path, s.data(), s.size());
}

/// Encodes `image` with OpenCV (format from the extension of `path`, e.g. ".png") and
/// writes it atomically. `image` is passed to cv::imencode as is (BGR order for colour).
Status WriteImageAtomically(const std::string& path, const cv::Mat& image,
                            const std::vector<int>& params = {});

/// Creates a folder and its parents; ok if it exists already.
Status MakeDirectories(const std::string& path);

/// Removes the temporary files that WriteFileAtomically left under `dir` (recursively) when
/// its process was killed mid-write: names ending in ".tmp.<pid>.<n>" whose process no longer
/// runs. Temporaries of live processes (a concurrent shard) are kept. Returns how many were
/// removed; a missing folder removes nothing.
int RemoveStaleTemporaries(const std::string& dir);

/// Checks a name taken from input (a frame id, a file stem) before it becomes part of an output
/// path: non-empty, at most 200 bytes, not "." or "..", no '/' or '\\', no control characters.
/// `what` names the value in the error (e.g. "frame id").
Status ValidateNameComponent(const std::string& name, const std::string& what);

}  // namespace dlf
