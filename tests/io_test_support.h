#pragma once
// Shared helpers for the loader tests (test_io.cpp, test_dicom.cpp): the shared data
// folder, a temporary folder per test, the one-line error check, and running the voxray
// executable (test_cli.cpp too).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>

#include "core/error.h"

namespace voxray::test {

inline const std::filesystem::path kSharedData = VOXRAY_SHARED_DATA;

#define SKIP_WITHOUT_SHARED_DATA()                                                                  \
  do {                                                                                            \
    if (!std::filesystem::is_directory(::voxray::test::kSharedData))                              \
      GTEST_SKIP() << "shared data folder " << ::voxray::test::kSharedData                        \
                   << " is absent; real-volume test skipped";                                     \
  } while (0)

// A fresh folder per test, removed afterwards.
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = std::filesystem::path(::testing::TempDir()) /
            ("voxray_io_" + std::string(info->test_suite_name()) + "_" + info->name() + "_" +
             std::to_string(::getpid()));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// The error must be a voxray::Error on one line that names `path`; no library may write
// to stderr on the way.
inline void expectLoadError(const std::function<void()>& load, const std::filesystem::path& path,
                            const std::string& mentions = "") {
  ::testing::internal::CaptureStderr();
  std::string message;
  bool threw = false;
  try {
    load();
  } catch (const Error& e) {
    threw = true;
    message = e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "threw a non-voxray exception: " << e.what();
  }
  const std::string noise = ::testing::internal::GetCapturedStderr();
  ASSERT_TRUE(threw) << "expected voxray::Error for " << path;
  EXPECT_NE(message.find(path.string()), std::string::npos) << "message does not name the path: " << message;
  EXPECT_EQ(message.find('\n'), std::string::npos) << "message has a newline: " << message;
  EXPECT_EQ(message.find('\r'), std::string::npos) << "message has a carriage return: " << message;
  if (!mentions.empty()) {
    EXPECT_NE(message.find(mentions), std::string::npos) << "message lacks \"" << mentions << "\": " << message;
  }
  EXPECT_TRUE(noise.empty()) << "stderr noise: " << noise;
}

inline std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

struct CommandResult {
  int exit_code = -1;
  std::string out, err;
};

// Runs `voxray ARGS`, its stdout and stderr caught in files under `scratch`; `env` is put
// before the command ("NAME='value' ").
inline CommandResult runVoxray(const std::string& args, const std::filesystem::path& scratch,
                               const std::string& env = "") {
  const std::filesystem::path out = scratch / "stdout.txt", err = scratch / "stderr.txt";
  const std::string cmd =
      env + "'" + VOXRAY_EXE + "' " + args + " >'" + out.string() + "' 2>'" + err.string() + "'";
  const int status = std::system(cmd.c_str());
  CommandResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}

}  // namespace voxray::test
