#include "eto/util/profile.h"

namespace eto {

namespace {
thread_local Profile* active = nullptr;
}  // namespace

void Profile::Add(const Profile& other) {
  for (const auto& [stage, t] : other.ms) ms[stage] += t;
  for (const auto& [name, n] : other.counts) counts[name] += n;
}

ProfileScope::ProfileScope(Profile& sink) : previous_(active) { active = &sink; }
ProfileScope::~ProfileScope() { active = previous_; }

Profile* ActiveProfile() { return active; }

void AddStageTime(const std::string& stage, double ms) {
  if (active) active->ms[stage] += ms;
}

void CountEvent(const std::string& name, int64_t n) {
  if (active) active->counts[name] += n;
}

}  // namespace eto
