#include "eto/matching/factory.h"

#include <fmt/ranges.h>

#include <filesystem>

#include "eto/matching/classical_matcher.h"
#include "eto/matching/eto_matcher.h"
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
      {"eto", "ETO network (the shipped model, or --model FILE)", &model::CreateEtoMatcher},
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
  MatcherOptions o = options;
  if (o.method == "eto" && o.model_path.empty()) o.model_path = DefaultModelPath();
  for (const Method& m : Methods())
    if (o.method == m.name) return m.create(o);
  throw InvalidInput(fmt::format("unknown matching method '{}'; available: {}", options.method,
                                 fmt::join(MatcherNames(), ", ")));
}

std::string ShippedModelName() { return ETO_MODEL_NAME; }

std::string DefaultModelPath() {
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const auto installed =
        exe.parent_path().parent_path() / ETO_INSTALL_DATADIR / "eto" / ETO_MODEL_NAME;
    if (std::filesystem::exists(installed, ec)) return installed.string();
  }
  // A program linking an installed libeto: the install prefix's copy.
  if (std::filesystem::exists(ETO_INSTALLED_MODEL, ec)) return ETO_INSTALLED_MODEL;
  return ETO_DEFAULT_MODEL;
}

}  // namespace eto
