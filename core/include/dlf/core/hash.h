// Content hashes of files (for provenance: which model file produced an output).
#pragma once

#include <dlf/core/status.h>

#include <string>

namespace dlf {

/// SHA-256 of a file's bytes as 64 lower-case hex digits (what `sha256sum` prints), computed
/// with OpenSSL's EVP interface, reading 1 MiB at a time. Errors name the file: missing,
/// unreadable, a read error.
Result<std::string> Sha256OfFile(const std::string& path);

}  // namespace dlf
