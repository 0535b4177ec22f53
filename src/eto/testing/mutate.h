// Byte-level mutations for fuzz-style tests of the loaders.
#pragma once

#include <random>
#include <string>

namespace eto::testing {

// One random mutation of `bytes`: flipped bits, overwritten bytes, a truncation, a deleted,
// duplicated or inserted chunk, or an extreme number written over a digit run (so that
// headers claim huge sizes). `focus` > 0 keeps most edits in the first `focus` bytes (a
// header).
std::string Mutate(const std::string& bytes, std::mt19937& rng, size_t focus = 0);

}  // namespace eto::testing
