// File helpers: whole-file reads with clear errors, and atomic writes.
#pragma once

#include <string>

namespace eto {

// Reads a whole file. `what` names it in errors ("image", "pairs file", ...). Throws
// InvalidInput when the path is missing, a directory, or unreadable.
std::string ReadFile(const std::string& path, const std::string& what);
// The same for a text file: a UTF-8 byte-order mark at its start (as some editors write) is
// dropped, so that it does not become part of the first token.
std::string ReadTextFile(const std::string& path, const std::string& what);

// Writes `contents` to a new temporary file next to `path` (unpredictable name, created
// exclusively), flushes it, renames it over `path` and syncs the folder, so readers see either
// the old file or the complete new one. A replaced file keeps its permissions; a symbolic link
// keeps being a link (its target is replaced); a target that is not a regular file (a device,
// a FIFO) is written in place, never replaced. Temporaries that killed writers left behind
// are removed. Throws InvalidInput when the folder does not exist or is not writable.
void WriteFileAtomic(const std::string& path, const std::string& contents);

}  // namespace eto
