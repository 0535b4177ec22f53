#include "eto/matchers/factory.h"

#include <fmt/ranges.h>

#include "eto/features/classical_matcher.h"
#include "eto/model/eto_matcher.h"
#include "eto/util/check.h"

namespace eto {

namespace {

struct Method {
  const char* name;
  const char* description;
  std::unique_ptr<Matcher> (*create)(const MatcherOptions&);
};

const std::vector<Method>& Methods() {
  static const std::vector<Method> methods = {
      {"eto", "ETO network (needs --model FILE)", &model::CreateEtoMatcher},
      {"sift", "OpenCV SIFT + Lowe ratio test + mutual check", &CreateClassicalMatcher},
      {"orb", "OpenCV ORB + Hamming ratio test + mutual check", &CreateClassicalMatcher},
      {"akaze", "OpenCV AKAZE + Hamming ratio test + mutual check", &CreateClassicalMatcher},
  };
  return methods;
}

}  // namespace

std::vector<std::string> MatcherNames() {
  std::vector<std::string> names;
  for (const Method& m : Methods()) names.emplace_back(m.name);
  return names;
}

std::string MatcherDescription(const std::string& name) {
  for (const Method& m : Methods())
    if (name == m.name) return m.description;
  return {};
}

std::unique_ptr<Matcher> CreateMatcher(const MatcherOptions& options) {
  options.Check();
  for (const Method& m : Methods())
    if (options.method == m.name) return m.create(options);
  throw InvalidInput(fmt::format("unknown matching method '{}'; available: {}", options.method,
                                 fmt::join(MatcherNames(), ", ")));
}

}  // namespace eto
