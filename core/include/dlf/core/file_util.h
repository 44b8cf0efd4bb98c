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

/// The temporary name WriteFileAtomically writes `path` under before renaming it into place:
/// "<path>.dlf-tmp.<owner>.<pid>.<n>", owner = this host's name (letters, digits, '-') and the
/// inode of this process's PID namespace ("node7-4026531836"), pid = this process, n = a
/// per-process counter. The owner makes pids unambiguous across hosts and containers.
std::string TemporaryPathFor(const std::string& path);

/// Removes the temporaries of TemporaryPathFor's form under `dir` (recursively) that a killed
/// writer left behind, and nothing else (other names, a user's "notes.tmp.2024.12" included,
/// are never touched):
///  - written by this host and PID namespace: removed when their process no longer runs;
///  - written elsewhere (another node, container or PID namespace, e.g. a concurrent shard on
///    a shared --out): removed only when not modified for `lease_seconds` (default one hour;
///    a single file write never lasts that long), so an in-flight write is never deleted.
/// Returns how many were removed; a missing folder removes nothing.
int RemoveStaleTemporaries(const std::string& dir, double lease_seconds = 3600.0);

/// Checks a name taken from input (a frame id, a file stem) before it becomes part of an output
/// path: non-empty, at most 200 bytes, not "." or "..", no '/' or '\\', no control characters.
/// `what` names the value in the error (e.g. "frame id").
Status ValidateNameComponent(const std::string& name, const std::string& what);

}  // namespace dlf
