#include "eto/testing/mutate.h"

#include <algorithm>
#include <cctype>

namespace eto::testing {

std::string Mutate(const std::string& bytes, std::mt19937& rng, size_t focus) {
  std::string s = bytes;
  if (s.empty()) return std::string(1, static_cast<char>(rng()));
  const auto pos = [&] {
    const size_t range = focus > 0 && rng() % 4 != 0 ? std::min(focus, s.size()) : s.size();
    return static_cast<size_t>(rng() % range);
  };
  const int edits = 1 + static_cast<int>(rng() % 4);
  for (int e = 0; e < edits && !s.empty(); ++e) {
    switch (rng() % 7) {
      case 0:  // flip one bit
        s[pos()] ^= static_cast<char>(1u << (rng() % 8));
        break;
      case 1:  // overwrite a few bytes
        for (int k = 0, p = static_cast<int>(pos()); k < 4 && p + k < static_cast<int>(s.size());
             ++k)
          s[p + k] = static_cast<char>(rng());
        break;
      case 2:  // truncate
        s.resize(pos());
        break;
      case 3: {  // delete a chunk
        const size_t p = pos();
        s.erase(p, 1 + rng() % 64);
        break;
      }
      case 4: {  // duplicate a chunk
        const size_t p = pos();
        s.insert(p, s.substr(p, 1 + rng() % 64));
        break;
      }
      case 5:  // insert random bytes
        s.insert(pos(), std::string(1 + rng() % 8, static_cast<char>(rng())));
        break;
      default: {  // replace a run of digits by an extreme number
        size_t p = pos();
        while (p < s.size() && !std::isdigit(static_cast<unsigned char>(s[p]))) ++p;
        if (p >= s.size()) break;
        size_t q = p;
        while (q < s.size() && std::isdigit(static_cast<unsigned char>(s[q]))) ++q;
        static const char* kNumbers[] = {
            "0", "-1", "4294967295", "99999999999999999999", "1e308", "-2147483648", "65536"};
        s.replace(p, q - p, kNumbers[rng() % 7]);
        break;
      }
    }
  }
  return s;
}

}  // namespace eto::testing
