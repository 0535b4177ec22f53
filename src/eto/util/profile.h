// Per-stage timing of the matching pipeline, collected on demand.
//
// Code marks its stages with StageTimer (or adds to a stage directly); the times go to the
// Profile of the innermost ProfileScope alive on the calling thread, and nowhere when there
// is none (the cost is then one thread-local read). Stages are exclusive: a stage that calls
// another stops its timer first, so the stages of one call add up to at most its time.
#pragma once

#include <cstdint>
#include <map>
#include <string>

#include "eto/util/timer.h"

namespace eto {

// Wall time in ms per stage name.
using StageTimes = std::map<std::string, double>;

struct Profile {
  StageTimes ms;
  std::map<std::string, int64_t> counts;  // events per name (e.g. network passes)
  // Adds another profile's times and counts (of other pairs, or of other threads).
  void Add(const Profile& other);
};

// Collects the calling thread's stage times into `sink` while alive.
class ProfileScope {
 public:
  explicit ProfileScope(Profile& sink);
  ~ProfileScope();
  ProfileScope(const ProfileScope&) = delete;
  ProfileScope& operator=(const ProfileScope&) = delete;

 private:
  Profile* previous_;
};

// The calling thread's active profile, or nullptr.
Profile* ActiveProfile();

// Adds `ms` to a stage, and `n` to a count, of the active profile (if any).
void AddStageTime(const std::string& stage, double ms);
void CountEvent(const std::string& name, int64_t n = 1);

// Adds the time from its construction to Stop() (or its end) to a stage.
class StageTimer {
 public:
  explicit StageTimer(const char* stage) : stage_(ActiveProfile() ? stage : nullptr) {}
  ~StageTimer() { Stop(); }
  void Stop() {
    if (stage_) AddStageTime(stage_, timer_.ElapsedMs());
    stage_ = nullptr;
  }
  StageTimer(const StageTimer&) = delete;
  StageTimer& operator=(const StageTimer&) = delete;

 private:
  const char* stage_;
  Timer timer_;
};

}  // namespace eto
