// Debian's arv-fake-gv-camera-0.8 on loopback, for the tests that need a real
// GigE Vision device to grab from, kill and bring back (the Aravis driver's
// and the daemon's).
#pragma once

#include <sys/types.h>

#include <string>

namespace combwatch::testing {

inline constexpr const char* kFakeGvCamera = "/usr/bin/arv-fake-gv-camera-0.8";

// The fake listens on an interface address, and lo has only 127.0.0.1: one
// fake at a time on this machine owns UDP port 3956 there. Test processes
// (ctest runs each test in its own) take this lock for the fake's lifetime.
class LoopbackLock {
 public:
  LoopbackLock();
  ~LoopbackLock();
  LoopbackLock(const LoopbackLock&) = delete;
  LoopbackLock& operator=(const LoopbackLock&) = delete;

 private:
  int fd_ = -1;
};

// The fake camera process on `address`, serial "CW<pid>"; its output goes to
// /dev/null. Killed (SIGKILL) by Kill() or the destructor.
class FakeGvCamera {
 public:
  explicit FakeGvCamera(const std::string& address, int lost_per_thousand = 0);
  ~FakeGvCamera();
  FakeGvCamera(const FakeGvCamera&) = delete;
  FakeGvCamera& operator=(const FakeGvCamera&) = delete;
  bool started() const { return pid_ > 0; }
  void Kill();

 private:
  pid_t pid_ = -1;
};

// True once a UDP socket is bound to 127.0.0.1:3956 (/proc/net/udp lists
// it as 0100007F:0F74), i.e. the fake is ready for Open.
bool FakeGvCameraListening();

}  // namespace combwatch::testing
