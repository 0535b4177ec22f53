// The thread policy: the count beside other load, and the load reading itself.
#include "eto/util/runtime.h"

#include <gtest/gtest.h>

#include <atomic>
#include <mutex>
#include <set>
#include <stdexcept>
#include <vector>
#include <chrono>
#include <thread>

namespace eto {
namespace {

TEST(ThreadsBesideLoad, LeavesTheCoresOtherProcessesHold) {
  EXPECT_EQ(ThreadsBesideLoad(2, 2, 0.0), 2);
  EXPECT_EQ(ThreadsBesideLoad(2, 2, 0.3), 2);  // a little background work
  EXPECT_EQ(ThreadsBesideLoad(2, 2, 0.6), 1);  // about a core taken
  EXPECT_EQ(ThreadsBesideLoad(2, 2, 1.9), 1);  // never fewer than one
  EXPECT_EQ(ThreadsBesideLoad(8, 16, 10.2), 6);
  EXPECT_EQ(ThreadsBesideLoad(4, 16, 3.0), 4);  // never more than asked
  EXPECT_EQ(ThreadsBesideLoad(0, 2, 0.0), 1);
  EXPECT_EQ(ThreadsBesideLoad(3, 2, -1.0), 2);  // no reading: the cores, at most
}

// This process's own work does not count as other load: a thread of ours spinning for 0.6 s
// leaves the reading near what the rest of the machine does (well under the core we spin).
TEST(OthersBusyCores, DoesNotCountThisProcess) {
  OthersBusyCores();  // starts an interval
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(600);
  std::atomic<long> spins{0};
  std::thread busy([&] {
    while (std::chrono::steady_clock::now() < until) spins.fetch_add(1);
  });
  busy.join();
  const double others = OthersBusyCores();
  ASSERT_GE(others, 0.0) << "/proc/stat or /proc/self/stat unreadable";
  EXPECT_LE(others, AvailableCores());
  EXPECT_GT(spins.load(), 0);
}

// A reading needs 0.2 s of interval: a call sooner reads nothing and keeps the interval's
// start, so that the next call spans the whole of it.
TEST(OthersBusyCores, NeedsAnIntervalOfAFifthOfASecond) {
  std::this_thread::sleep_for(std::chrono::milliseconds(250));
  ASSERT_GE(OthersBusyCores(), 0.0) << "/proc/stat or /proc/self/stat unreadable";
  EXPECT_LT(OthersBusyCores(), 0.0);
  std::this_thread::sleep_for(std::chrono::milliseconds(120));
  EXPECT_LT(OthersBusyCores(), 0.0);
  std::this_thread::sleep_for(std::chrono::milliseconds(120));
  EXPECT_GE(OthersBusyCores(), 0.0);  // 0.24 s since the reading the first call took
}

// A pinned worker thread runs its own count, which the load adaptation and SetNumThreads on
// it leave alone, while the other threads keep theirs.
TEST(PinThreadsOfThisThread, GivesTheThreadItsOwnCount) {
  const int before = NumThreads();
  SetThreadAdaptation(false);
  SetNumThreads(2);
  int pinned = 0, after_calls = 0;
  std::set<std::thread::id> ran_on;
  std::thread worker([&] {
    PinThreadsOfThisThread(1);
    pinned = NumThreads();
    SetThreadAdaptation(true);
    AdaptThreadsToLoad();
    SetNumThreads(2);
    after_calls = NumThreads();
    std::mutex m;
    ParallelChunks(64, 1, [&](int64_t, int64_t) {
      std::lock_guard<std::mutex> lock(m);
      ran_on.insert(std::this_thread::get_id());
    });
  });
  worker.join();
  EXPECT_EQ(pinned, 1);
  EXPECT_EQ(after_calls, 1);
  EXPECT_EQ(ran_on.size(), 1u);  // its parallel work on itself alone
  EXPECT_EQ(NumThreads(), 2);    // the calling thread's count stays
  SetThreadAdaptation(false);
  EXPECT_EQ(CoresBesideLoad(), 2);  // no adaptation: the requested count
  SetNumThreads(before);
  SetThreadAdaptation(true);
}

}  // namespace

TEST(ParallelChunks, CoversTheRangeOnceOnEveryThread) {
  const int before = NumThreads();
  SetThreadAdaptation(false);
  SetNumThreads(2);
  std::vector<std::atomic<int>> seen(1000);
  std::mutex m;
  std::set<std::thread::id> threads;
  ParallelChunks(1000, 7, [&](int64_t begin, int64_t end) {
    ASSERT_LE(end - begin, 7);
    for (int64_t i = begin; i < end; ++i) ++seen[i];
    {
      std::lock_guard<std::mutex> lock(m);
      threads.insert(std::this_thread::get_id());
    }
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  });
  for (const auto& s : seen) EXPECT_EQ(s.load(), 1);
  if (AvailableCores() >= 2) EXPECT_EQ(threads.size(), 2u);
  EXPECT_THROW(ParallelChunks(10, 1, [](int64_t, int64_t) { throw std::runtime_error("x"); }),
               std::runtime_error);
  ParallelChunks(0, 4, [](int64_t, int64_t) { FAIL() << "no chunk of an empty range"; });
  SetNumThreads(before);
  SetThreadAdaptation(true);
}
}  // namespace eto
