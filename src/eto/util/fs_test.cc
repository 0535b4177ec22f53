#include "eto/util/fs.h"

#include <gtest/gtest.h>

#include <filesystem>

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

}  // namespace
}  // namespace eto
