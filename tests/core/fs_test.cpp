#include "core/fs.h"

#include <gtest/gtest.h>

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <filesystem>

#include "core/error.h"
#include "test_util.h"

namespace pinnbake {

namespace {
int count_files(const test::TempDir& dir) {
  int files = 0;
  for (auto& e : std::filesystem::directory_iterator(dir.path)) (void)e, ++files;
  return files;
}
}  // namespace

TEST(Sha256, KnownVectors) {
  // FIPS 180-2 test vectors.
  EXPECT_EQ(sha256_hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

// Positioned whole transfers (the spill file and AtomicFile): a write at an offset past the end leaves a
// zero gap, as the file read back through std::ifstream (read_file) shows; a read past the end is false
// with errno 0, so callers can say "truncated".
TEST(WriteAllAt, WritesAtOffsetsAndReadsBackOrReportsTheEnd) {
  test::TempDir dir;
  const auto p = (dir / "f.bin").string();
  const int fd = ::open(p.c_str(), O_RDWR | O_CREAT | O_TRUNC, 0644);
  ASSERT_GE(fd, 0);
  EXPECT_TRUE(write_all_at(fd, "abc", 3, 0));
  EXPECT_TRUE(write_all_at(fd, "xyz", 3, 5));
  char got[3] = {};
  EXPECT_TRUE(read_all_at(fd, got, 3, 5));
  EXPECT_EQ(std::string(got, 3), "xyz");
  errno = EINVAL;
  EXPECT_FALSE(read_all_at(fd, got, 3, 7));  // only one byte left
  EXPECT_EQ(errno, 0);
  ::close(fd);
  EXPECT_EQ(read_file(p), std::string("abc\0\0xyz", 8));
}

TEST(WriteFileAtomic, ReplacesAndLeavesNoTemporaries) {
  test::TempDir dir;
  const auto p = (dir / "a.txt").string();
  write_file_atomic(p, "one");
  write_file_atomic(p, "two");
  EXPECT_EQ(read_file(p), "two");
  EXPECT_EQ(count_files(dir), 1);
}

TEST(WriteFileAtomic, MissingFolderIsAnIoError) {
  EXPECT_NE(test::error_message([] { write_file_atomic("/nonexistent-folder/x/a.txt", "x"); }, Exit::io)
                .find("/nonexistent-folder/x/a.txt"),
            std::string::npos);
}

TEST(AtomicFile, PiecesAtOffsetsAppearOnlyOnCommit) {
  test::TempDir dir;
  const auto p = (dir / "a.txt").string();
  write_file_atomic(p, "old");
  {
    AtomicFile f(p);
    f.write_at(3, "def", 3);
    f.write_at(0, "abc", 3);
    EXPECT_EQ(read_file(p), "old");  // readers see the old file until the commit
    f.commit();
  }
  EXPECT_EQ(read_file(p), "abcdef");
  EXPECT_EQ(count_files(dir), 1);
}

// An error half-way (the writer throws before commit): the old file stays and no temporary is left.
TEST(AtomicFile, DestroyedUncommittedLeavesTheOldFileAndNoTemporary) {
  test::TempDir dir;
  const auto p = (dir / "a.txt").string();
  write_file_atomic(p, "old");
  {
    AtomicFile f(p);
    f.write_at(0, "partial", 7);
  }
  EXPECT_EQ(read_file(p), "old");
  EXPECT_EQ(count_files(dir), 1);
}

TEST(SameFile, SpellingsOfOneFileExistingOrNot) {
  test::TempDir dir;
  const std::string a = (dir / "a.txt").string();
  EXPECT_TRUE(same_file(a, (dir / "sub" / ".." / "a.txt").string()));  // neither exists yet
  write_file_atomic(a, "x");
  EXPECT_TRUE(same_file(a, (dir / "." / "a.txt").string()));
  EXPECT_FALSE(same_file(a, (dir / "b.txt").string()));
}

}  // namespace pinnbake
