#include "eto/util/fs.h"

#include <gtest/gtest.h>

#include <fcntl.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <string>

#include "eto/testing/scratch.h"
#include "eto/util/check.h"

namespace eto {
namespace {

TEST(Fs, AtomicWriteReplacesFileAndLeavesNoTemporary) {
  const std::string dir = testing::ScratchDir();
  const std::string path = dir + "/out.txt";
  WriteFileAtomic(path, "first");
  WriteFileAtomic(path, "second");
  EXPECT_EQ(ReadFile(path, "file"), "second");
  int entries = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir)) ++entries;
  EXPECT_EQ(entries, 1);
}

TEST(Fs, MissingFolderAndFileGiveClearErrors) {
  try {
    WriteFileAtomic("/nonexistent_folder_eto/x.txt", "x");
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("does not exist"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadFile("/nonexistent_file_eto.txt", "pairs file"), InvalidInput);
  EXPECT_THROW(ReadFile(testing::ScratchDir(), "pairs file"), InvalidInput);
}

mode_t ModeOf(const std::string& path) {
  struct stat st {};
  EXPECT_EQ(::lstat(path.c_str(), &st), 0) << path;
  return st.st_mode;
}

// The old writer opened `.NAME.tmp<PID>` with O_CREAT|O_TRUNC: a link planted there redirected
// the write. The temporary's name is now unpredictable and created exclusively.
TEST(Fs, AtomicWriteDoesNotFollowALinkPlantedAtATemporaryName) {
  const std::string dir = testing::ScratchDir();
  WriteFileAtomic(dir + "/victim.txt", "precious");
  std::filesystem::create_symlink(dir + "/victim.txt",
                                  dir + "/.out.json.tmp" + std::to_string(::getpid()));
  WriteFileAtomic(dir + "/out.json", "{}");
  EXPECT_EQ(ReadFile(dir + "/victim.txt", "victim"), "precious");
  EXPECT_EQ(ReadFile(dir + "/out.json", "out"), "{}");
}

TEST(Fs, AtomicWriteKeepsAReplacedFilesModeAndALinkALink) {
  const std::string dir = testing::ScratchDir();
  const std::string secret = dir + "/secret.json";
  WriteFileAtomic(secret, "old");
  ASSERT_EQ(::chmod(secret.c_str(), 0600), 0);
  WriteFileAtomic(secret, "new");
  EXPECT_EQ(ModeOf(secret) & 07777, 0600u);
  EXPECT_EQ(ReadFile(secret, "secret"), "new");
  // A link given as the output stays a link; its target gets the contents.
  std::filesystem::create_symlink("secret.json", dir + "/link.json");
  WriteFileAtomic(dir + "/link.json", "through the link");
  EXPECT_TRUE(S_ISLNK(ModeOf(dir + "/link.json")));
  EXPECT_EQ(ReadFile(secret, "secret"), "through the link");
  EXPECT_EQ(ModeOf(secret) & 07777, 0600u);
}

TEST(Fs, AtomicWriteRefusesAFifoWithoutReaderInsteadOfReplacingOrWaiting) {
  const std::string dir = testing::ScratchDir();
  const std::string fifo = dir + "/pipe";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0644), 0);
  const auto t0 = std::chrono::steady_clock::now();
  try {
    WriteFileAtomic(fifo, "data");
    ADD_FAILURE() << "a FIFO without a reader must be refused";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("FIFO"), std::string::npos) << e.what();
  }
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(5));
  EXPECT_TRUE(S_ISFIFO(ModeOf(fifo)));
}

// Device nodes are written in place (never replaced by a regular file): on copies of
// /dev/full and /dev/null made in a scratch folder, which needs root.
TEST(Fs, AtomicWriteWritesDevicesInPlace) {
  if (::geteuid() != 0) GTEST_SKIP() << "making device nodes needs root";
  const std::string dir = testing::ScratchDir();
  const std::string full = dir + "/full", null = dir + "/null";
  ASSERT_EQ(::mknod(full.c_str(), S_IFCHR | 0666, makedev(1, 7)), 0);
  ASSERT_EQ(::mknod(null.c_str(), S_IFCHR | 0666, makedev(1, 3)), 0);
  try {
    WriteFileAtomic(full, "data");
    ADD_FAILURE() << "writing /dev/full must fail";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("space"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(S_ISCHR(ModeOf(full)));
  WriteFileAtomic(null, "data");
  EXPECT_TRUE(S_ISCHR(ModeOf(null)));
}

// A write killed before its rename leaves its temporary; the next write of the same file
// removes those of processes that no longer run, and leaves a running writer's alone.
TEST(Fs, AtomicWriteRemovesTemporariesOfKilledWriters) {
  const std::string dir = testing::ScratchDir();
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  ASSERT_GT(child, 0);
  ::waitpid(child, nullptr, 0);
  const std::string stale = dir + "/.out.txt.tmp" + std::to_string(child) + ".Ab12Cd";
  const std::string live = dir + "/.out.txt.tmp" + std::to_string(::getpid()) + ".Ef34Gh";
  WriteFileAtomic(stale, "half");
  WriteFileAtomic(live, "busy");
  WriteFileAtomic(dir + "/out.txt", "done");
  EXPECT_FALSE(std::filesystem::exists(stale));
  EXPECT_TRUE(std::filesystem::exists(live));
}

}  // namespace
}  // namespace eto
