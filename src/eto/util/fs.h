// File helpers: whole-file reads with clear errors, and atomic writes.
#pragma once

#include <string>

namespace eto {

// Reads a whole file. `what` names it in errors ("image", "pairs file", ...). Throws
// InvalidInput when the path is missing, a directory, or unreadable.
std::string ReadFile(const std::string& path, const std::string& what);

// Writes `contents` to a temporary file next to `path`, flushes it, and renames it over
// `path`, so readers see either the old file or the complete new one. Throws InvalidInput
// when the folder does not exist or is not writable.
void WriteFileAtomic(const std::string& path, const std::string& contents);

}  // namespace eto
