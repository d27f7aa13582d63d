#include "tests/support/fake_gv_camera.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <vector>

extern char** environ;

namespace combwatch::testing {

LoopbackLock::LoopbackLock() {
  fd_ = ::open("/tmp/combwatch-arv-fake-gv.lock", O_RDWR | O_CREAT | O_CLOEXEC, 0666);
  if (fd_ >= 0) ::flock(fd_, LOCK_EX);
}

LoopbackLock::~LoopbackLock() {
  if (fd_ >= 0) ::close(fd_);
}

FakeGvCamera::FakeGvCamera(const std::string& address, int lost_per_thousand) {
  std::vector<std::string> args = {kFakeGvCamera, "-i", address, "-s", "CW" + std::to_string(::getpid())};
  if (lost_per_thousand > 0) args.insert(args.end(), {"-r", std::to_string(lost_per_thousand)});
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
  if (posix_spawn(&pid_, kFakeGvCamera, &actions, nullptr, argv.data(), environ) != 0) pid_ = -1;
  posix_spawn_file_actions_destroy(&actions);
}

FakeGvCamera::~FakeGvCamera() { Kill(); }

void FakeGvCamera::Kill() {
  if (pid_ <= 0) return;
  ::kill(pid_, SIGKILL);
  ::waitpid(pid_, nullptr, 0);
  pid_ = -1;
}

bool FakeGvCameraListening() {
  std::ifstream udp("/proc/net/udp");
  std::string line;
  while (std::getline(udp, line))
    if (line.find(" 0100007F:0F74 ") != std::string::npos) return true;
  return false;
}

}  // namespace combwatch::testing
