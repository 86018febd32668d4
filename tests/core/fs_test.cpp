#include "core/fs.h"

#include <gtest/gtest.h>

#include <fcntl.h>
#include <sys/stat.h>
#include <time.h>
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

namespace {
struct stat stat_of(const std::string& p) {
  struct stat st{};
  EXPECT_EQ(::lstat(p.c_str(), &st), 0) << p;
  return st;
}
// Sets p's times an hour back, so that a write that touches it shows.
void age(const std::string& p) {
  struct timespec t[2];
  ::clock_gettime(CLOCK_REALTIME, &t[0]);
  t[0].tv_sec -= 3600;
  t[1] = t[0];
  ASSERT_EQ(::utimensat(AT_FDCWD, p.c_str(), t, 0), 0);
}
}  // namespace

// A re-bake of an unchanged input: the output that already holds the bytes is kept (the same inode, so
// nothing was renamed over it), with its times set to now as a replacement's would be; no temporary is left.
TEST(WriteFileAtomic, KeepsAnOutputThatHoldsTheBytesAndTouchesIt) {
  test::TempDir dir;
  const auto p = (dir / "a.glb").string();
  write_file_atomic(p, "same bytes");
  age(p);
  const struct stat before = stat_of(p);
  write_file_atomic(p, "same bytes");
  const struct stat after = stat_of(p);
  EXPECT_EQ(after.st_ino, before.st_ino);
  EXPECT_GT(after.st_mtime, before.st_mtime + 3000);
  EXPECT_EQ(read_file(p), "same bytes");
  EXPECT_EQ(count_files(dir), 1);

  // The streamed writer (the EXR's) alike.
  age(p);
  {
    AtomicFile f(p);
    f.write_at(5, "bytes", 5);
    f.write_at(0, "same ", 5);
    f.commit();
  }
  EXPECT_EQ(stat_of(p).st_ino, before.st_ino);
  EXPECT_GT(stat_of(p).st_mtime, before.st_mtime + 3000);
  EXPECT_EQ(count_files(dir), 1);
}

// Anything else is replaced as before: other bytes of the same length, a longer or shorter file, and a
// file with the same bytes that the rename would not make again (another mode, a second link, a symlink).
TEST(WriteFileAtomic, ReplacesWhatIsNotTheSameFileWithTheSameBytes) {
  test::TempDir dir;
  const auto p = (dir / "a.txt").string();
  const auto replaced = [&](const std::string& bytes) {
    const ino_t old = stat_of(p).st_ino;
    write_file_atomic(p, bytes);
    EXPECT_EQ(read_file(p), bytes);
    EXPECT_TRUE(S_ISREG(stat_of(p).st_mode));
    EXPECT_EQ(stat_of(p).st_mode & 07777, 0644u);
    return stat_of(p).st_ino != old;
  };
  write_file_atomic(p, "abcdef");
  EXPECT_TRUE(replaced("abcdeg"));
  EXPECT_TRUE(replaced("abcdegh"));
  EXPECT_TRUE(replaced("abc"));
  ASSERT_EQ(::chmod(p.c_str(), 0600), 0);
  EXPECT_TRUE(replaced("abc"));
  const auto link = (dir / "link.txt").string();
  ASSERT_EQ(::link(p.c_str(), link.c_str()), 0);
  EXPECT_TRUE(replaced("abc"));
  EXPECT_EQ(read_file(link), "abc");  // the other name keeps the old file
  const auto target = (dir / "target.txt").string();
  write_file_atomic(target, "abc");
  ASSERT_EQ(::unlink(p.c_str()), 0);
  ASSERT_EQ(::symlink(target.c_str(), p.c_str()), 0);
  EXPECT_TRUE(replaced("abc"));  // the name is a file of its own now, the symlink's target untouched
  EXPECT_EQ(count_files(dir), 3);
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
