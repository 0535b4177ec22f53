#include "eto/data/pairs.h"

#include <gtest/gtest.h>

#include <random>

#include "eto/testing/mutate.h"
#include "eto/testing/scratch.h"
#include "eto/util/check.h"
#include "eto/util/fs.h"

namespace eto {
namespace {

const char* kPoseLine =
    "a.jpg b.jpg 0 1 500 0 320 0 500 240 0 0 1 510 0 321 0 511 241 0 0 1 "
    "1 0 0 0.5 0 1 0 0.1 0 0 1 -0.2 0 0 0 1\n";

std::string Write(const std::string& name, const std::string& text) {
  const std::string path = testing::ScratchDir() + "/" + name;
  WriteFileAtomic(path, text);
  return path;
}

void ExpectParseError(const std::string& text, bool pose, const std::string& fragment) {
  const std::string path = Write("bad.txt", text);
  try {
    if (pose)
      ReadPosePairs(path);
    else
      ReadHomographyPairs(path);
    FAIL() << "expected an error for: " << text;
  } catch (const InvalidInput& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find(fragment), std::string::npos) << msg;
  }
}

TEST(Pairs, ReadsHomographyPairsWithCommentsAndGroups) {
  const std::string path = Write("h.txt",
                                 "# header comment\n\n"
                                 "x/img1.ppm x/img2.ppm 1 0 5 0 1 -3 0 0 0.5 mygroup\n"
                                 "  /abs/a.png y/b.png 2 0 0 0 2 0 0 0 1\n");
  const auto pairs = ReadHomographyPairs(path);
  ASSERT_EQ(pairs.size(), 2u);
  EXPECT_EQ(pairs[0].group, "mygroup");
  EXPECT_EQ(pairs[0].name0, "x/img1.ppm");
  EXPECT_EQ(pairs[0].image0, path.substr(0, path.rfind('/')) + "/x/img1.ppm");
  EXPECT_DOUBLE_EQ(pairs[0].H(0, 2), 5.0);
  EXPECT_DOUBLE_EQ(pairs[0].H(2, 2), 0.5);  // stored as read
  EXPECT_EQ(pairs[1].image0, "/abs/a.png");
  EXPECT_EQ(pairs[1].group, "all");  // no group token and an absolute path
  const auto derived = ReadHomographyPairs(Write("d.txt", "x/a.png x/b.png 1 0 0 0 1 0 0 0 1\n"));
  EXPECT_EQ(derived[0].group, "x");  // no group token: the first folder
  const auto rooted = ReadHomographyPairs(path, "/data");
  EXPECT_EQ(rooted[0].image1, "/data/x/img2.ppm");
}

TEST(Pairs, ReadsPosePairs) {
  const auto pairs = ReadPosePairs(Write("p.txt", kPoseLine));
  ASSERT_EQ(pairs.size(), 1u);
  const PosePair& p = pairs[0];
  EXPECT_EQ(p.rot0, 0);
  EXPECT_EQ(p.rot1, 1);
  EXPECT_DOUBLE_EQ(p.K0(0, 2), 320);
  EXPECT_DOUBLE_EQ(p.K1(1, 1), 511);
  EXPECT_DOUBLE_EQ(p.t[0], 0.5);
  EXPECT_DOUBLE_EQ(p.t[2], -0.2);
  EXPECT_DOUBLE_EQ(p.R(1, 1), 1.0);
}

// Name pairs from any list whose lines start with two names; as image paths, relative to
// the list's folder or to the given root, absolute ones kept.
TEST(Pairs, NamePairsAndImagePaths) {
  const std::string path = Write("names.txt", "# c\nsub/a.jpg b.jpg 1 2 3\n/abs/c.png d.png\n");
  const auto names = ReadNamePairs(path);
  ASSERT_EQ(names.size(), 2u);
  EXPECT_EQ(names[0], (std::pair<std::string, std::string>{"sub/a.jpg", "b.jpg"}));
  const std::string folder = path.substr(0, path.rfind('/'));
  const auto images = ReadImagePairs(path);
  EXPECT_EQ(images[0].first, folder + "/sub/a.jpg");
  EXPECT_EQ(images[1].first, "/abs/c.png");
  EXPECT_EQ(ReadImagePairs(path, "/data")[0].second, "/data/b.jpg");
  try {
    ReadNamePairs(Write("one.txt", "a.jpg\n"));
    FAIL() << "a line with one name was accepted";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("one.txt:1"), std::string::npos) << e.what();
  }
}

TEST(Pairs, MalformedLinesNameFileAndLine) {
  ExpectParseError("a b 1 0 0 0 1 0 0 0\n", false, ":1: expected");
  ExpectParseError("# c\na b 1 0 0 0 1 0 0 0 1 g\na b 1 0 zero 0 1 0 0 0 1 g\n", false,
                   ":3: token 5 ('zero') is not a finite number");
  ExpectParseError("a b 1 0 0 0 1 0 0 0 nan g\n", false, "not a finite number");
  ExpectParseError("a b 1 1 1 1 1 1 1 1 1 g\n", false, "singular");
  ExpectParseError("# only comments\n\n", false, "lists no pairs");
  ExpectParseError(std::string(kPoseLine) + "a b 0 0 1 2 3\n", true, ":2: expected 38 tokens");
  std::string rot = kPoseLine;
  rot.replace(rot.find(" 0 1 500"), 8, " 7 1 500");
  ExpectParseError(rot, true, "rotation");
  std::string notR = kPoseLine;
  notR.replace(notR.find("1 0 0 0.5"), 9, "2 0 0 0.5");
  ExpectParseError(notR, true, "not a rotation");
  EXPECT_THROW(ReadPosePairs("/nonexistent/pairs.txt"), InvalidInput);
  ExpectParseError("a b 1 0 0 0 1 0 0 0 1e999 g\n", false, "not a finite number");
}

// A byte-order mark at the start of the file is not part of the first path; a tiny entry
// (1e-308, which strtod reports as an underflow) is a finite number.
TEST(Pairs, ByteOrderMarkAndTinyNumbers) {
  const auto pairs = ReadHomographyPairs(Write("bom.txt",
                                               "\xEF\xBB\xBF"
                                               "a.png b.png 1 1e-308 0 0 1 0 0 0 1 g\n"));
  ASSERT_EQ(pairs.size(), 1u);
  EXPECT_EQ(pairs[0].name0, "a.png");
  EXPECT_DOUBLE_EQ(pairs[0].H(0, 1), 1e-308);
}

// Thousands of mutated pair files through both readers: parsed, or InvalidInput with the
// file named; never another exception or a crash.
TEST(Pairs, SurviveMutatedFiles) {
  const std::string dir = testing::ScratchDir();
  const std::string homography =
      "# c\nv/a.png v/b.png 0.9 0.1 5 -0.1 1.1 3 1e-5 0 1 g\nv/a.png v/c.png 1 0 0 0 1 0 0 0 1\n";
  const std::string pose = std::string(kPoseLine) + kPoseLine;
  std::mt19937 rng(5);
  int ok = 0, rejected = 0;
  for (int i = 0; i < 3000; ++i) {
    const bool is_pose = i % 2 == 1;
    const std::string path = dir + "/p.txt";
    WriteFileAtomic(path, testing::Mutate(is_pose ? pose : homography, rng));
    try {
      if (is_pose)
        ReadPosePairs(path);
      else
        ReadHomographyPairs(path);
      ++ok;
    } catch (const InvalidInput& e) {
      ASSERT_NE(std::string(e.what()).find("p.txt"), std::string::npos) << e.what();
      ++rejected;
    }
  }
  EXPECT_GT(ok, 100);
  EXPECT_GT(rejected, 100);
}

}  // namespace
}  // namespace eto
