#include "eto/util/profile.h"

#include <gtest/gtest.h>

#include <chrono>
#include <thread>

namespace eto {
namespace {

void Sleep(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }

TEST(Profile, CollectsStagesOfTheInnermostScopeOnItsThreadOnly) {
  {
    StageTimer nowhere("lost");  // no scope: recorded nowhere, and harmless
    CountEvent("lost");
  }
  Profile outer, inner, other;
  {
    ProfileScope scope(outer);
    {
      StageTimer t("a");
      Sleep(20);
    }
    {
      ProfileScope nested(inner);
      StageTimer t("b");
      Sleep(5);
      t.Stop();
      Sleep(20);  // after Stop: not counted
      CountEvent("passes", 2);
    }
    std::thread([&] {
      StageTimer t("thread");  // another thread has no scope
      ProfileScope own(other);
      AddStageTime("c", 7);
    }).join();
    CountEvent("passes");
    EXPECT_EQ(ActiveProfile(), &outer);
  }
  EXPECT_EQ(ActiveProfile(), nullptr);
  EXPECT_EQ(outer.ms.size(), 1u);
  EXPECT_GE(outer.ms.at("a"), 19.0);
  EXPECT_EQ(outer.counts.at("passes"), 1);
  EXPECT_EQ(inner.ms.size(), 1u);
  EXPECT_GE(inner.ms.at("b"), 4.0);
  EXPECT_LT(inner.ms.at("b"), 20.0);
  EXPECT_EQ(inner.counts.at("passes"), 2);
  EXPECT_EQ(other.ms.at("c"), 7.0);
  EXPECT_EQ(other.ms.count("thread"), 0u);
  // Profiles of other threads add up stage by stage and count by count.
  Profile all;
  all.Add(inner);
  all.Add(other);
  all.Add(other);
  EXPECT_EQ(all.ms.at("b"), inner.ms.at("b"));
  EXPECT_EQ(all.ms.at("c"), 14.0);
  EXPECT_EQ(all.counts.at("passes"), 2);
}

}  // namespace
}  // namespace eto
