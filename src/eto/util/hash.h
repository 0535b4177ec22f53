// A stable, fast, non-cryptographic hash (FNV-1a, 64 bit): the same value on every machine
// and run (unlike std::hash). Used for shard assignment and weight-file checksums.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string_view>

namespace eto {

inline uint64_t Fnv1a(const void* data, size_t size, uint64_t h = 1469598103934665603ull) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < size; ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
  return h;
}

inline uint64_t Fnv1a(std::string_view text) { return Fnv1a(text.data(), text.size()); }

}  // namespace eto
