// Output formats: .npy headers as NumPy writes them, PNG signatures, and atomic replacement of files.
#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <sstream>

#include "irvol/error.hpp"
#include "irvol/io.hpp"

namespace irvol {
namespace {

namespace fs = std::filesystem;

fs::path fresh_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("irvol-io-test-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::string read_all(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(Npy, HeaderIsVersion1WithAlignedData) {
  const std::string bytes = npy_bytes(std::vector<float>{1.0f, 2.0f, 3.0f, 4.0f, 5.0f, 6.0f}, {1, 2, 3});
  ASSERT_GE(bytes.size(), 10u);
  EXPECT_EQ(bytes.substr(0, 6), "\x93NUMPY");
  EXPECT_EQ(bytes[6], '\x01');
  EXPECT_EQ(bytes[7], '\x00');
  const std::size_t header_length = static_cast<unsigned char>(bytes[8]) | (static_cast<unsigned char>(bytes[9]) << 8);
  EXPECT_EQ((10 + header_length) % 64, 0u);
  const std::string header = bytes.substr(10, header_length);
  const std::string dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 2, 3), }";
  EXPECT_EQ(header.substr(0, dict.size()), dict);
  EXPECT_EQ(header.back(), '\n');
  EXPECT_EQ(header.find_first_not_of(' ', dict.size()), header_length - 1) << "padding must be spaces";
  ASSERT_EQ(bytes.size(), 10 + header_length + 6 * sizeof(float));
  float last = 0.0f;
  std::memcpy(&last, &bytes[bytes.size() - 4], 4);
  EXPECT_EQ(last, 6.0f);
}

TEST(Npy, OneDimensionalShapeHasTrailingComma) {
  const std::string bytes = npy_bytes(std::vector<std::int32_t>{-1, 7}, {2});
  EXPECT_NE(bytes.find("'descr': '<i4'"), std::string::npos);
  EXPECT_NE(bytes.find("'shape': (2,)"), std::string::npos);
  const std::string u8 = npy_bytes(std::vector<std::uint8_t>{1, 0, 1}, {3});
  EXPECT_NE(u8.find("'descr': '|u1'"), std::string::npos);
}

TEST(Npy, ShapeMismatchIsAnError) { EXPECT_THROW(npy_bytes(std::vector<float>{1.0f, 2.0f}, {3}), IoError); }

TEST(Png, EncodesWithSignatureAndRejectsBadSizes) {
  Image image;
  image.width = 3;
  image.height = 2;
  image.rgb.assign(18, 200);
  const std::string png = png_bytes(image);
  EXPECT_EQ(png.substr(0, 8), "\x89PNG\r\n\x1a\n");
  image.rgb.pop_back();
  EXPECT_THROW(png_bytes(image), IoError);
}

TEST(AtomicWrite, ReplacesTheFileAndLeavesNoTemporary) {
  const fs::path dir = fresh_dir("replace");
  write_file_atomic(dir / "a.txt", "first");
  write_file_atomic(dir / "a.txt", "second");
  EXPECT_EQ(read_all(dir / "a.txt"), "second");
  int entries = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    (void)e;
    ++entries;
  }
  EXPECT_EQ(entries, 1);
  fs::remove_all(dir);
}

TEST(AtomicWrite, FailureKeepsThePreviousFile) {
  const fs::path dir = fresh_dir("keep");
  write_file_atomic(dir / "a.txt", "precious");
  // The target is now a directory with content: the rename must fail and the old content survive elsewhere.
  fs::create_directories(dir / "blocked" / "inner");
  EXPECT_THROW(write_file_atomic(dir / "blocked", "x"), IoError);
  EXPECT_TRUE(fs::is_directory(dir / "blocked" / "inner"));
  EXPECT_THROW(write_file_atomic(dir / "missing-dir" / "a.txt", "x"), IoError);
  EXPECT_EQ(read_all(dir / "a.txt"), "precious");
  int entries = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    (void)e;
    ++entries;
  }
  EXPECT_EQ(entries, 2) << "no temporary file may be left behind";
  fs::remove_all(dir);
}

TEST(OutputDirectory, AFileInTheWayIsRefused) {
  const fs::path dir = fresh_dir("notdir");
  write_file_atomic(dir / "file", "x");
  EXPECT_THROW(ensure_writable_directory(dir / "file"), IoError);
  EXPECT_NO_THROW(ensure_writable_directory(dir / "new" / "nested"));
  EXPECT_TRUE(fs::is_directory(dir / "new" / "nested"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace irvol
